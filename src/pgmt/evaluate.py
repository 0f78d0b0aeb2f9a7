"""Evaluating a checkpoint on the matched protocol (`pgmt.eval`) with an env built for it."""

from __future__ import annotations

import dataclasses
import logging
import math
from pathlib import Path

import numpy as np

from pgmt.build import build_env, load_eval_policy, motion_set_record, protocol_env_config
from pgmt.config import ConfigError, to_mapping
from pgmt.hardware import with_num_envs
from pgmt.rl.rundir import launch_overrides
from pgmt.runconfig import RunConfig, parse_saved, pretrain_key, variant_of

log = logging.getLogger("pgmt.run")


def horizon_frames(horizon_s: float, control_dt: float, fps: float) -> int:
    """Motion frames an episode of ``horizon_s`` reads (the last one included)."""
    return math.ceil(round(horizon_s / control_dt) * control_dt * fps - 1e-6) + 1


def eval_clips(cfg: RunConfig, motions, control_dt: float) -> np.ndarray:
    """``[C]`` bool: the clips the protocol may use (long enough for a moving reference over
    the whole horizon, unless ``eval.held_frames``); an error naming the fix if none is."""
    num_frames = motions.num_frames.cpu().numpy()
    if cfg.eval.held_frames:
        return np.ones(len(num_frames), bool)
    need = horizon_frames(cfg.eval.horizon_s, control_dt, motions.fps)
    ok = num_frames >= need + 1
    if not ok.any():
        longest = int(num_frames.argmax())
        raise ValueError(
            f"no clip of the motion set lasts the {cfg.eval.horizon_s:g}-s evaluation horizon "
            f"with a start to choose (longest: {motions.clip_names[longest]}, "
            f"{(num_frames[longest] - 1) / motions.fps:.1f} s): evaluate on real motions "
            "(motion=lafan1), shorten eval.horizon_s, or pass eval.held_frames=true (the last "
            "frame is then held; results say so)"
        )
    return ok


def evaluate_checkpoint(cfg: RunConfig, checkpoint: Path, run_dir: Path, motions) -> Path:
    """Evaluate ``checkpoint`` on the matched protocol of ``cfg.eval``; writes the result JSON."""
    from pgmt.eval.coverage import SIGMA_WARN, reference_coverage, warn_uncovered
    from pgmt.eval.protocol import episode_specs
    from pgmt.eval.results import build_result, collect, write_result
    from pgmt.eval.runner import reference_nonflat_shares, run_protocol
    from pgmt.rl.checkpoint import load_checkpoint
    from pgmt.terrain import FAMILIES

    ev = cfg.eval
    state = load_checkpoint(checkpoint, map_location=cfg.device)
    if "config" not in state or "stage" not in state:
        raise ValueError(f"{checkpoint} is not a pgmt training checkpoint (no stage/config)")
    trained = parse_saved(state["config"])
    if cfg.row and trained.row != cfg.row:
        raise ConfigError(
            f"{checkpoint} was trained as row {trained.row!r}, not {cfg.row!r}: its result "
            f"would stand in the paper's table as {cfg.row!r}. Evaluate it under its own row "
            f"({'+ablation=' + trained.row if trained.row else 'no +ablation'}), or without "
            "+ablation for a result outside the table"
        )
    # the protocol's env (`protocol_env_config`) on the protocol's terrain and seeds
    env_cfg = protocol_env_config(trained.env, state["stage"], ev.horizon_s, ev.randomization)
    num_episodes = len(ev.families) * len(ev.levels) * ev.episodes_per_cell
    eval_cfg = dataclasses.replace(cfg, env=env_cfg)
    if not ev.randomization:  # the nominal robot's elevation map: the true heights
        eval_cfg = dataclasses.replace(eval_cfg, elevation=cfg.elevation.uncorrupted())
    eval_cfg = with_num_envs(eval_cfg, min(ev.batch_size, num_episodes))
    env = build_env(eval_cfg, "inject", motions, seed=ev.protocol_seed)
    pushes = ev.push_specs()
    env.set_disturbances(pushes)
    policy = load_eval_policy(state, env)
    coverage = []
    if policy.normalizer is not None:
        coverage = reference_coverage(motions, policy.normalizer, env.layout.default_joint_pos)
        warn_uncovered(coverage)
    horizon_steps = round(ev.horizon_s / env.dt)
    tags = [motions.tag_names[int(t)] for t in motions.tag_ids.tolist()]
    allowed = None
    if env.curriculum is not None and hasattr(env.curriculum, "max_level_table"):
        table = env.curriculum.max_level_table(motions.tag_names).cpu().numpy()  # [tags, F]
        fam_index = [list(FAMILIES).index(f) for f in ev.families]
        allowed = np.stack([table[motions.tag_ids.cpu().numpy(), f] >= 0 for f in fam_index])
    long_enough = eval_clips(cfg, motions, env.dt)  # [C] bool
    allowed = long_enough[None].repeat(len(ev.families), 0) if allowed is None else (
        allowed & long_enough[None]
    )  # fmt: skip
    specs = episode_specs(ev.protocol_seed, ev.episodes_per_cell, ev.families, ev.levels,
                          tags, allowed)  # fmt: skip
    num_frames = motions.num_frames.cpu().numpy()
    start_frames = specs.start_frames(num_frames, 0 if ev.held_frames else horizon_frames(
        ev.horizon_s, env.dt, motions.fps))  # fmt: skip
    tile_cols = specs.tile_columns({f: env.terrain.family_columns(f) for f in ev.families})
    shares = reference_nonflat_shares(env, specs, start_frames, tile_cols)
    medians = {f: float(np.median(shares[specs.family_id == i])) for i, f in enumerate(ev.families)}
    log.info("median share of each episode's reference on non-flat ground: %s",
             ", ".join(f"{f} {m:.2f}" for f, m in medians.items()))  # fmt: skip
    low = {f: m for f, m in medians.items() if f != "flat" and m < ev.min_nonflat_share}
    if low:
        raise ValueError(
            f"the protocol's references hardly meet the terrain of {sorted(low)} (median share "
            f"of frames with a foot on non-flat ground {low}, below "
            f"eval.min_nonflat_share={ev.min_nonflat_share}): evaluate motions that travel "
            "(motion=lafan1) over a long enough horizon, or lower eval.min_nonflat_share"
        )
    log.info("evaluating %s on %d matched episodes of %g s", checkpoint, len(specs), ev.horizon_s)
    metrics = run_protocol(env, policy, specs, start_frames, tile_cols, horizon_steps,
                           ev.contact_force_threshold_n, pushes=pushes)  # fmt: skip
    result = build_result(
        row=cfg.row or trained.row or "adhoc", checkpoint=str(checkpoint),
        config=to_mapping(trained),
        specs=specs, metrics=metrics, clip_names=motions.clip_names,
        protocol_seed=ev.protocol_seed, episodes_per_cell=ev.episodes_per_cell,
        horizon_s=ev.horizon_s, horizon_steps=horizon_steps, start_frames=start_frames,
        pushes=pushes,
    )  # fmt: skip
    lost = int(metrics.sim_overflow.sum())
    if lost:
        log.warning("%d of %d episodes lost contacts or constraint rows in the physics (the "
                    "`sim_overflow` column; mjwarp: raise sim.njmax / sim.nconmax)",
                    lost, len(specs))  # fmt: skip
    result["protocol"]["held_frames"] = bool(ev.held_frames)
    result["protocol"]["randomization"] = bool(env_cfg.randomization.enabled)
    result["protocol"]["ref_nonflat_share_median"] = medians
    result["protocol"]["excluded_clips"] = [
        n for n, ok in zip(motions.clip_names, long_enough.tolist(), strict=True) if not ok
    ]
    if ev.videos > 0:
        from pgmt.render.eval_videos import write_episode_videos

        result["videos"] = write_episode_videos(
            env, policy, specs, start_frames, tile_cols, metrics, ev.videos,
            min(ev.video_s, ev.horizon_s), run_dir / "videos", ev.contact_force_threshold_n,
        )  # fmt: skip
    result["motion_set"] = motion_set_record(cfg, motions)
    result["reference_coverage"] = {"sigma": SIGMA_WARN, "clips": [c.as_dict() for c in coverage]}
    path = write_result(result, run_dir / ev.result_name)
    if cfg.row:
        stage1_dir = Path(cfg.cache_dir) / f"pretrain-{pretrain_key(cfg)}"
        runs = [stage1_dir, run_dir] if cfg.stage == "inject" else [run_dir]
        metrics_paths = [d / "metrics.jsonl" for d in runs if (d / "metrics.jsonl").is_file()]
        # a run of the row with other learning-relevant values (a sweep's job) is its variant
        variant = variant_of(launch_overrides(Path(checkpoint).parent.parent))
        collected = collect(run_dir, Path(cfg.results_dir), metrics_paths=metrics_paths,
                            result_name=ev.result_name, row=cfg.row, variant=variant)  # fmt: skip
        log.info("result collected as %s", collected)
    return path
