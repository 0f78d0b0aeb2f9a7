"""What ``python -m pgmt.sim2sim`` does: load, build, run one episode, and describe it."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pgmt.sim2sim.loop import Terminations, run_episode
from pgmt.sim2sim.policy import OnnxPolicy, PolicyFileError
from pgmt.sim2sim.reference import ReferenceTrack
from pgmt.sim2sim.world import ModelError, World, build_model, load_spec


class Sim2SimError(ValueError):
    """A request the loop cannot carry out; the message names the fix."""


def carried_out(work: Callable[[], Any]) -> Any | None:
    """``work()``, or None after a one-line error on stderr where it raised `Sim2SimError`."""
    try:
        return work()
    except Sim2SimError as err:
        print(f"error: {' '.join(str(err).split())}", file=sys.stderr)
        return None


def load_clip(path: str, control_dt_s: float):
    """The clip at ``path`` processed at the control rate (`pgmt.motion.process_clip`)."""
    from pgmt.motion import MotionConfig, MotionFormatError, process_clip, read_clip

    if not Path(path).is_file():
        raise Sim2SimError(f"--motion {path}: no such file")
    try:
        return process_clip(read_clip(path), MotionConfig(fps=round(1.0 / control_dt_s, 6)))
    except (MotionFormatError, OSError) as err:
        raise Sim2SimError(f"--motion: {err}") from None


def training_terrain(config: dict[str, Any], seed: int):
    """The policy's training terrain (its saved ``terrain`` config) generated with ``seed``."""
    from pgmt.config import from_mapping
    from pgmt.terrain import TerrainConfig, generate_terrain

    return generate_terrain(from_mapping(TerrainConfig, config.get("terrain")), seed=seed)


def physics_step(exported_dt_s: float, control_dt_s: float, physics_hz: float | None):
    """``(physics dt, decimation)`` for ``physics_hz`` (None: the exported physics step)."""
    if physics_hz is None:
        return exported_dt_s, round(control_dt_s / exported_dt_s)
    dt = 1.0 / physics_hz
    decimation = round(control_dt_s / dt)
    if decimation < 1 or abs(decimation * dt - control_dt_s) > 1e-9:
        raise Sim2SimError(
            f"--physics-hz {physics_hz:g}: the control step {control_dt_s:g} s must be a whole "
            f"number of physics steps (e.g. --physics-hz {1 / control_dt_s * 20:g})"
        )
    return dt, decimation


@dataclass
class Setup:
    """Everything one command's episodes share: the policy, the world, the clip and the ground."""

    policy: OnnxPolicy
    world: World
    track: ReferenceTrack
    start_frame: int
    horizon_steps: int
    terminations: Terminations
    terrain: Any  # a pgmt.terrain.Terrain, or None: the floor plane
    tile: tuple[int, int] | None
    physics_dt_s: float
    describe: dict[str, Any]  # what the result says of the setup


def prepare(args: argparse.Namespace) -> Setup:
    """The setup of ``args`` (the command's options); `Sim2SimError` naming the fix."""
    try:
        policy = OnnxPolicy(args.policy)
    except PolicyFileError as err:
        raise Sim2SimError(str(err)) from None
    s = policy.spec
    clip = load_clip(args.motion, s.control_dt_s)
    start = round(args.start * clip.fps)
    if not 0 <= start < clip.num_frames:
        raise Sim2SimError(
            f"--start {args.start:g}: clip {clip.name} lasts {clip.duration_s:.2f} s"
        )
    duration = (
        args.duration if args.duration is not None else (clip.num_frames - 1 - start) / clip.fps
    )
    horizon = max(1, round(duration / s.control_dt_s))
    terrain = tile = None
    level = 0
    if args.terrain is not None:
        from pgmt.render.tiles import pick_tile

        terrain = training_terrain(s.config, args.seed)
        try:
            tile = pick_tile(terrain, *args.terrain, seed=args.seed)
        except ValueError as err:
            raise Sim2SimError(f"--terrain {args.terrain[0]}:{args.terrain[1]}: {err}") from None
        level = tile[0]
    dt, decimation = physics_step(s.physics_dt_s, s.control_dt_s, args.physics_hz)
    try:
        model = build_model(load_spec(args.mjcf), terrain, dt if args.physics_hz else None)
        world = World(model, decimation, s.kp, s.kd, s.effort_limit)
    except ModelError as err:
        raise Sim2SimError(str(err)) from None
    where = "floor" if tile is None else f"{args.terrain[0]} L{level} (tile {tile})"
    describe = {
        "policy": str(args.policy),
        "checkpoint": policy.metadata.get("checkpoint"),
        "clip": clip.name,
        "motion": str(args.motion),
        "start_s": start / clip.fps,
        "start_frame": start,
        "duration_s": horizon * s.control_dt_s,
        "ground": where,
        "model": "pgmt G1 MJCF" if args.mjcf is None else str(args.mjcf),
        "actuation": "position servos" if world.servo else "PD torques in the loop",
        "imu": "free joint (ideal)" if world.ideal_imu else "imu_pelvis gyro + framequat",
        "physics_hz": 1.0 / dt,
        "control_hz": 1.0 / s.control_dt_s,
        "robot": "nominal: no observation noise, delay or changed dynamics",
    }
    return Setup(policy, world, ReferenceTrack(clip, s.frame_offsets_steps), start, horizon,
                 Terminations.of(s.config, level), terrain, tile, dt, describe)  # fmt: skip


def episode(setup: Setup, contact_threshold_n: float = 5.0, pushes=(), on_step=None) -> dict:
    """The metrics of one episode of ``setup`` (with ``pushes``, `pgmt.sim2sim.pushes.Push`)."""
    t = setup.terrain
    return run_episode(
        setup.policy, setup.world, setup.track, setup.start_frame, setup.horizon_steps,
        setup.terminations, ground=t, spawn_xy=None if t is None else t.tile_center_w(*setup.tile),
        contact_threshold_n=contact_threshold_n, pushes=pushes, on_step=on_step,
    )  # fmt: skip


def run(args: argparse.Namespace) -> dict[str, Any]:
    setup = prepare(args)
    s = setup.policy.spec
    recorder = None
    if args.video:
        from pgmt.render.gl import RenderUnavailable
        from pgmt.render.video import VideoDependencyError, check_video
        from pgmt.sim2sim.video import EpisodeVideo

        try:
            check_video(args.video, 1.0 / s.control_dt_s, args.size)
            recorder = EpisodeVideo(args.video, s.control_dt_s, args.size, setup.terrain,
                                    setup.tile, setup.track.clip.name,
                                    args.contact_threshold)  # fmt: skip
        except (ValueError, RenderUnavailable, VideoDependencyError) as err:
            raise Sim2SimError(f"--video {args.video}: {err}") from None
    pushes = list(getattr(args, "push", None) or [])
    try:
        metrics = episode(setup, args.contact_threshold, pushes,
                          None if recorder is None else recorder.frame)  # fmt: skip
    finally:
        if recorder is not None:
            recorder.close()
    return {
        **setup.describe,
        "pushes": [p.as_dict() for p in pushes],
        "video": None if recorder is None else str(recorder.path),
        "metrics": metrics,
    }
