"""The env of a stream-driven checkpoint, and the loop that runs its policy and measures how
it tracked."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from pgmt import robot
from pgmt.envs.reference import StreamSource
from pgmt.stream.frames import FrameProcessor, stream_clip


def stream_env(
    state: dict, fps: float, stream: StreamSource, seed: int,
    terrain: tuple[str, int] | None = None,
) -> tuple:
    """The matched evaluation's env for a checkpoint ``state`` with ``stream`` as its reference,
    on ``terrain`` = (family, level), a tile of the training terrain (default: stage 1 its
    training floor, stage 2 a flat tile), and the tile's spec fields (``set_episode_specs``
    keywords; none on the floor). The robot starts on a flat spot near the tile's centre (the
    env's placement). Its motion library is one frame of the default pose: the episode's
    bookkeeping only (every reference read, the first state included, is the stream's)."""
    import numpy as np

    from pgmt.build import build_env
    from pgmt.motion.library import MotionLibrary
    from pgmt.play import play_config
    from pgmt.render.tiles import pick_tile

    standing = FrameProcessor(fps)
    height = standing.info.default_root_height
    standing.add(np.array([[0.0, 0.0, height]]), np.array([[1.0, 0.0, 0.0, 0.0]]),
                 robot.DEFAULT_JOINT_POS[None].astype(np.float64))  # fmt: skip
    motions = MotionLibrary([stream_clip(standing.take(final=True), fps)])
    cfg = play_config(state, num_envs=1, horizon_s=24 * 3600.0)
    if terrain is None and state["stage"] == "inject":
        terrain = ("flat", 0)
    env = build_env(cfg, "pretrain" if terrain is None else "inject", motions, seed,
                    reference=stream)  # fmt: skip
    tile = {}
    if terrain is not None:
        level, col = pick_tile(env.terrain, *terrain, seed=seed)
        tile = dict(terrain_levels=torch.tensor([level]), terrain_cols=torch.tensor([col]))
    return env, tile


@dataclass
class TrackingRecord:
    """What one run of `track` measured (means over its steps)."""

    steps: int
    body_pos_error_m: float
    """mean body position error, root-centric (`pgmt.eval.metrics.body_pos_error_m`)"""
    joint_error_rad: float
    """root mean square joint angle error"""
    fell: bool


def track(
    env, policy, max_steps: int, before_step: Callable[[int], bool] | None = None
) -> TrackingRecord:
    """Run env 0's episode under the deterministic ``policy`` for up to ``max_steps`` steps;
    ``before_step(k)`` runs before step ``k`` and may end the run (False)."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from pgmt.eval.metrics import body_pos_error_m, joint_sq_error_mean

    td = env.reset()
    pos_err = joint_sq = 0.0
    steps, fell = 0, False
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        for k in range(max_steps):
            if before_step is not None and not before_step(k):
                break
            stepped, td = env.step_and_maybe_reset(policy(td))
            ro = env.eval_readout()
            pos_err += float(body_pos_error_m(ro["body_pos_w"], ro["body_quat_w"],
                                              ro["ref_body_pos_w"], ro["ref_body_quat_w"])[0])
            joint_sq += float(joint_sq_error_mean(ro["joint_pos"], ro["ref_joint_pos"])[0])
            steps += 1
            if bool(stepped.get(("next", "terminated"))[0]):
                fell = True
                break
    n = max(steps, 1)
    return TrackingRecord(steps, pos_err / n, (joint_sq / n) ** 0.5, fell)
