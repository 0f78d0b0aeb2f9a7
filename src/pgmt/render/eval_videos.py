"""Videos of an evaluation's worst and best episodes (``eval.videos=N``), replayed exactly: the
same specs (clip, start frame, seed, tile) in the same env, rendered by `pgmt.render`."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import torch

log = logging.getLogger("pgmt.run")


def worst_and_best(metrics, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Episode rows ``([≤n], [≤n])``: the worst (failed soonest, then the largest body position
    error) and the best (completed, then the smallest error; longest among the failed where
    fewer completed), disjoint, each in rank order."""
    completed = np.asarray(metrics.completed, bool)
    length = np.asarray(metrics.length_steps)
    err = np.nan_to_num(np.asarray(metrics.body_pos_err_m, float), nan=np.inf)
    worst = np.lexsort((-err, length, completed))[:n]  # the last key sorts first
    rest = np.setdiff1d(np.arange(len(length)), worst)
    best = rest[np.lexsort((err[rest], -length[rest], ~completed[rest]))][:n]
    return worst, best


def write_episode_videos(
    env, policy, specs, start_frames: np.ndarray, tile_cols: np.ndarray, metrics, n: int,
    seconds: float, out_dir: Path, contact_force_threshold_n: float,
) -> list[dict]:  # fmt: skip
    """Replay the `worst_and_best` ``n`` episodes of ``metrics`` in ``env`` for their first
    ``seconds`` and write ``out_dir/{worst,best}-K-episode-I.mp4``. Returns per video its
    file, episode row and the replay's outcome; a missing renderer or video package is a
    warning (nothing written, ``[]``), never an error."""
    from pgmt.render.episode import render_episodes
    from pgmt.render.gl import RenderUnavailable, check_offscreen
    from pgmt.render.video import VideoDependencyError

    worst, best = worst_and_best(metrics, min(n, env.cfg.num_envs // 2))
    rows = np.concatenate([worst, best])
    names = [f"worst-{k}" for k in range(len(worst))] + [f"best-{k}" for k in range(len(best))]
    paths = [out_dir / f"{name}-episode-{int(i)}.mp4" for name, i in zip(names, rows, strict=True)]
    try:
        check_offscreen()
    except RenderUnavailable as err:
        log.warning("eval.videos: no video (%s)", err)
        return []
    dev = env.device
    col = lambda v: torch.as_tensor(np.asarray(v)[rows], dtype=torch.long, device=dev)  # noqa: E731
    env.set_episode_specs(
        torch.arange(len(rows), device=dev), clip_ids=col(specs.clip_id),
        start_frames=col(start_frames), episode_seeds=col(specs.rand_seed),
        terrain_levels=col(specs.level), terrain_cols=col(tile_cols),
    )  # fmt: skip
    out_dir.mkdir(parents=True, exist_ok=True)
    steps = max(1, round(seconds / env.dt))
    try:
        summaries = render_episodes(env, policy, steps, paths, env_ids=range(len(rows)),
                                    contact_force_threshold_n=contact_force_threshold_n)  # fmt: skip
    except (RenderUnavailable, VideoDependencyError) as err:
        log.warning("eval.videos: no video (%s)", err)
        return []
    log.info("eval.videos: %d worst and %d best episodes in %s", len(worst), len(best), out_dir)
    return [{"file": str(path), "episode": int(row), "rank": name, "steps": s.steps,
             "fell": bool(s.fell), "body_pos_err_mean_m": float(s.body_pos_err_mean_m)}
            for path, row, name, s in zip(paths, rows, names, summaries, strict=True)]  # fmt: skip
