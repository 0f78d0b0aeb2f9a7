"""Run the matched protocol: every policy faces the same episodes, batch by batch.

The runner gets a ready tracking env and a policy (``pgmt.run`` builds both); it fixes each
env's next episode from the protocol's specs, runs one episode per env for exactly
``horizon_steps`` control steps with the policy's mean action, and accumulates the per-step
errors (`EpisodeMetricsAccumulator`). The env's own time-out must lie beyond the horizon (the
caller sets it so), so an env that is still alive after ``horizon_steps`` steps completed its
episode and every ``done`` inside the loop is a termination (or an explicit clip-end signal,
which counts as not completed).

The step on which an env is done is not counted: with native auto-reset its read-out already
shows the next episode.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type
from tqdm.auto import tqdm

from pgmt.envs.placement import foot_patch, nonflat
from pgmt.eval.metrics import (
    EpisodeMetrics,
    EpisodeMetricsAccumulator,
    body_ori_error_rad,
    body_pos_error_m,
    foot_contact_from_force,
    joint_sq_error_mean,
)
from pgmt.eval.protocol import EpisodeSpecs
from pgmt.eval.recovery import PushRecovery
from pgmt.eval.results import concat_episode_metrics
from pgmt.pushes import Push


def _batches(env, specs: EpisodeSpecs, start_frames: np.ndarray, tile_cols: np.ndarray):
    """Per batch of ``env``'s size: the rows of the specs, after fixing them as the next
    episodes of the envs (the last batch padded with its last row)."""
    n, device = env.cfg.num_envs, env.device
    num_episodes = len(specs)
    for b in range(math.ceil(num_episodes / n)):
        rows = np.arange(b * n, min((b + 1) * n, num_episodes))
        padded = np.concatenate([rows, np.full(n - len(rows), rows[-1])])  # fill the last batch

        def col(values: np.ndarray, padded=padded) -> torch.Tensor:
            return torch.as_tensor(np.asarray(values)[padded], dtype=torch.long, device=device)

        env.set_episode_specs(
            torch.arange(n, device=device),
            clip_ids=col(specs.clip_id),
            start_frames=col(start_frames),
            episode_seeds=col(specs.rand_seed),
            terrain_levels=col(specs.level),
            terrain_cols=col(tile_cols),
        )
        yield rows


def reference_nonflat_shares(
    env, specs: EpisodeSpecs, start_frames: np.ndarray, tile_cols: np.ndarray
) -> np.ndarray:
    """``[E]`` share of each episode's window whose placed reference feet stand on non-flat
    ground: the episodes' starts only (a reset per batch, no step), the same for every policy."""
    out = np.empty(len(specs))
    for rows in _batches(env, specs, start_frames, tile_cols):
        env.reset()
        out[rows] = env.ref_nonflat_share[: len(rows)].cpu().numpy()
    return out


def run_protocol(
    env,
    policy,
    specs: EpisodeSpecs,
    start_frames: np.ndarray,
    tile_cols: np.ndarray,
    horizon_steps: int,
    contact_force_threshold_n: float,
    progress: bool = True,
    pushes: Sequence[Push] = (),
) -> EpisodeMetrics:
    """Per-episode metrics of ``policy`` on ``specs`` (rows in spec order).

    ``start_frames [E]`` and ``tile_cols [E]`` are the specs resolved against the env's motion
    library and terrain; ``policy`` maps an observation tensordict to one with ``"action"``.
    ``pushes``: the env's disturbances (`TrackingEnv.set_disturbances`), the first one's
    recovery time measured (`pgmt.eval.recovery`).
    """
    num_episodes = len(specs)
    if len(start_frames) != num_episodes or len(tile_cols) != num_episodes:
        raise ValueError("start_frames and tile_cols need one entry per episode spec")
    parts = []
    bar = tqdm(total=num_episodes, desc="eval episodes", disable=not progress, unit="ep")
    for rows in _batches(env, specs, start_frames, tile_cols):
        metrics = _run_batch(env, policy, horizon_steps, contact_force_threshold_n,
                             pushes[0] if pushes else None)  # fmt: skip
        parts.append(_take(metrics, len(rows)))
        bar.update(len(rows))
    bar.close()
    return concat_episode_metrics(parts)


@torch.no_grad()
def _run_batch(
    env, policy, horizon_steps: int, contact_threshold_n: float, push: Push | None = None
) -> EpisodeMetrics:
    n = env.cfg.num_envs
    device = env.device
    acc = EpisodeMetricsAccumulator(n, horizon_steps, device)
    recovery = PushRecovery(push, env.dt, n, device) if push is not None else None
    alive = torch.ones(n, dtype=torch.bool, device=device)
    terminated_early = torch.zeros(n, dtype=torch.bool, device=device)
    ended_by = torch.zeros_like(env.ended_by)  # [N, R] what ended each early termination
    overflowed = torch.zeros(n, dtype=torch.bool, device=device)  # physics lost contacts
    td: TensorDictBase = env.reset()
    ref_share = env.ref_nonflat_share.clone()
    feet = env.layout.feet
    patch = foot_patch(env.cfg.placement.foot_half_extent_m, device)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for step in range(horizon_steps):
            if step % 25 == 24 and not bool(alive.any()):  # every episode of the batch ended
                break
            stepped, td = env.step_and_maybe_reset(policy(td))
            nxt = stepped.get("next")
            done = nxt.get("done").reshape(n)
            terminated = nxt.get("terminated").reshape(n)
            ro = env.eval_readout()
            contact = foot_contact_from_force(ro["foot_contact_force_w"], contact_threshold_n)
            on_nonflat = None
            if env.ground is not None:
                feet_xy = ro["body_pos_w"][:, feet, :2]
                on_nonflat = nonflat(env.ground, feet_xy, env.cfg.placement, patch)
                on_nonflat = (on_nonflat & contact).any(-1)
            pos_err = body_pos_error_m(
                ro["body_pos_w"], ro["body_quat_w"], ro["ref_body_pos_w"], ro["ref_body_quat_w"]
            )
            if recovery is not None:
                recovery.update(step + 1, alive & ~done, pos_err)
            acc.update(
                active=alive & ~done,
                body_pos_err_m=pos_err,
                body_ori_err_rad=body_ori_error_rad(ro["body_quat_w"], ro["ref_body_quat_w"]),
                joint_sq_err_mean=joint_sq_error_mean(ro["joint_pos"], ro["ref_joint_pos"]),
                contact_pred=contact,
                contact_ref=ro["ref_contacts"],
                on_nonflat=on_nonflat,
            )
            ended_now = alive & done & terminated
            terminated_early |= ended_now
            ended_by |= ended_now.unsqueeze(-1) & env.ended_by
            overflowed |= alive & env.sim_overflowed
            alive &= ~done  # a clip-end truncation ends the episode short of the horizon
    return acc.finish(terminated_early, ref_nonflat_share=ref_share,
                      recovery_s=recovery.finish() if recovery is not None else None,
                      ended_by=ended_by, sim_overflow=overflowed)  # fmt: skip


def _take(metrics: EpisodeMetrics, count: int) -> EpisodeMetrics:
    """The first ``count`` episode records (drops the padding of the last batch)."""
    fields = {k: v[:count] for k, v in vars(metrics).items()}
    return type(metrics)(**fields)
