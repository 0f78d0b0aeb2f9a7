"""Watch a checkpoint's policy: ``python -m pgmt.play CHECKPOINT [--clip NAME] [--terrain
FAMILY:LEVEL] [--seed S] [--duration S] [--envs C] [--out PATH] [--gif] [--viewer]``.

Rolls the deterministic (mean-action) policy of a training checkpoint in C C-MuJoCo envs on the
CPU, every env on the chosen clip and terrain tile with its own episode seed (``seed + k``), and
writes one MP4 per env (a GIF too with ``--gif``) into the checkpoint's run folder
(``videos/``) or ``--out``: the robot, the reference as a translucent ghost, green soles where a
foot is in contact (the ghost's: the label it tracks), for stage-2 policies the elevation map
they observe (cyan; missing cells red) and the terrain encoder's token centres (magenta: the
learned glimpse locations of ``glimpse``), and the time, body position error and outcome
(completed or fell). ``--viewer`` shows the first env in MuJoCo's viewer instead (a desktop).

The env is the matched evaluation's (``python -m pgmt.run task=eval``): the trained observation
layout and randomisation, episodes fixed per env, no recovery starts, the clip's last frame held
past its end. A stage-1 checkpoint runs on its flat training floor unless ``--terrain`` is
given; a stage-2 one always runs on the terrain (``flat:0`` by default). Offscreen rendering
needs an OpenGL context: ``MUJOCO_GL=egl`` (or ``osmesa``) on a machine without a display.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pgmt.render.cli import add_view_arguments, positive_arg, tile_arg
from pgmt.render.gl import mujoco_gl_problem, viewer_problem
from pgmt.render.video import VIDEO_SUFFIXES


class PlayError(ValueError):
    """A request this command cannot carry out; the message names the fix."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m pgmt.play", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "checkpoint",
        help="a training checkpoint (runs/.../checkpoints/iter_*.pt; 'checkpoint=PATH' works too)",
    )
    p.add_argument("--clip", default=None, help="clip name in the motion set (default: its first)")
    p.add_argument(
        "--terrain",
        type=tile_arg,
        default=None,
        metavar="FAMILY:LEVEL",
        help="terrain tile, e.g. stairs:5 or flat (default: stage 1 the training "
        "floor, stage 2 flat:0)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="terrain, tile column and episode seeds (env k: seed + k)",
    )
    p.add_argument(
        "--duration",
        type=positive_arg,
        default=None,
        help="seconds to play (default: the clip from --start, at most 10 s)",
    )
    p.add_argument("--start", type=float, default=0.0, help="start time in the clip (s)")
    p.add_argument(
        "--commands",
        default=None,
        metavar="T:VX,VY,WZ;...",
        help="joystick instead of a clip (one env; --clip and --start unused): a scripted route "
        "(or FILE.json; 'keys' with --viewer: the keyboard) walked by motion matching over the "
        "motion set's locomotion clips (python -m pgmt.joystick)",
    )
    p.add_argument("--envs", type=int, default=1, help="envs to run, one video each")
    p.add_argument(
        "--motion",
        default=None,
        metavar="DATASET",
        help="motion set instead of the checkpoint's (file, folder, glob, builtin)",
    )
    p.add_argument(
        "--out", default=None, help="output file (.mp4/.gif) or folder (default: RUN/videos/)"
    )
    p.add_argument("--gif", action="store_true", help="also write a GIF next to each MP4")
    p.add_argument(
        "--fps",
        type=positive_arg,
        default=None,
        help="video frame rate (default: the control rate, 50 Hz)",
    )
    add_view_arguments(p, "show the first env in MuJoCo's viewer instead (needs a display)")
    return p


def run_dir_of(checkpoint: Path) -> Path:
    """The run folder of a checkpoint (``RUN/checkpoints/iter_*.pt`` -> ``RUN``)."""
    parent = checkpoint.resolve().parent
    return parent.parent if parent.name == "checkpoints" else parent


def load_training_state(path: Path) -> dict:
    """A training checkpoint's contents, or a `PlayError` saying why it cannot be played."""
    from pgmt.rl.checkpoint import CorruptCheckpointError, UnsafeCheckpointError, load_checkpoint

    try:
        state = load_checkpoint(path)
    except (FileNotFoundError, CorruptCheckpointError, UnsafeCheckpointError) as err:
        raise PlayError(" ".join(str(err).split())) from None
    if "config" not in state or "stage" not in state or "model" not in state:
        raise PlayError(f"{path} is not a pgmt training checkpoint (no stage/config/model)")
    return state


def play_config(state: dict, num_envs: int, horizon_s: float, dataset: str | None = None):
    """The run config of the play env: the trained one on the CPU with ``num_envs`` envs and
    the matched evaluation's episode rules (no recovery starts, no adaptive sampling, the
    clip's last frame held, a time-out 1 s beyond ``horizon_s``), ``dataset`` as the motion
    set if given."""
    import dataclasses

    from pgmt.build import protocol_env_config
    from pgmt.hardware import with_num_envs
    from pgmt.runconfig import parse_saved

    trained = parse_saved(state["config"])
    env = protocol_env_config(trained.env, state["stage"], horizon_s)
    motion = trained.motion
    if dataset is not None:
        motion = dataclasses.replace(motion, dataset=dataset)
    cfg = dataclasses.replace(trained, device="cpu", backend="mujoco", env=env, motion=motion)
    return with_num_envs(cfg, num_envs)


def _clip_id(motions, name: str | None) -> int:
    if name is None:
        return 0
    names = list(motions.clip_names)
    if name in names:
        return names.index(name)
    shown = ", ".join(names[:12]) + (f", ... ({len(names)} clips)" if len(names) > 12 else "")
    raise PlayError(f"--clip {name}: no clip of that name in the motion set; it has {shown}")


def _outputs(args, run_dir: Path, stem: str) -> list[list[Path]]:
    """Per env: the video file(s) to write (``--out`` a file, a folder, or ``RUN/videos/``)."""
    out = Path(args.out) if args.out is not None else run_dir / "videos"
    if out.suffix.lower() in VIDEO_SUFFIXES:
        base, kinds = out.with_suffix(""), [out.suffix.lower()]
    else:
        base, kinds = out / stem, [".mp4"]
    if args.gif and ".gif" not in kinds:
        kinds.append(".gif")
    tag = (lambda k: f"-env{k}") if args.envs > 1 else (lambda k: "")  # noqa: E731
    return [[base.with_name(base.name + tag(k) + kind) for kind in kinds] for k in range(args.envs)]


def _fix_episodes(env, args, clip: int, start_frame: int, tile) -> None:
    """Every env's next episode: ``clip`` from ``start_frame``, seed ``args.seed + k``, on
    ``tile`` = (level, col) when given."""
    import torch

    n, dev = args.envs, env.device
    ids = torch.arange(n, device=dev)
    specs = dict(clip_ids=torch.full((n,), clip, device=dev),
                 start_frames=torch.full((n,), start_frame, device=dev),
                 episode_seeds=args.seed + ids)  # fmt: skip
    if tile is not None:
        specs.update(terrain_levels=torch.full((n,), tile[0], device=dev),
                     terrain_cols=torch.full((n,), tile[1], device=dev))  # fmt: skip
    env.set_episode_specs(ids, **specs)


def play(args: argparse.Namespace) -> list:
    """Build the env and policy of ``args.checkpoint`` and write (or show) the episodes;
    returns their `pgmt.render.episode.EpisodeSummary` (empty with ``--viewer``)."""
    import torch

    from pgmt.build import build_env, load_eval_policy, load_motions
    from pgmt.config import ConfigError
    from pgmt.motion.formats import MotionFormatError
    from pgmt.render.episode import render_episodes, render_stride
    from pgmt.render.gl import check_offscreen
    from pgmt.render.renderer import FollowCamera
    from pgmt.render.tiles import pick_tile
    from pgmt.render.video import check_video
    from pgmt.robot import load_g1_model

    if args.envs < 1:
        raise PlayError(f"--envs {args.envs}: run at least 1 env")
    path = Path(args.checkpoint.removeprefix("checkpoint="))
    state = load_training_state(path)
    stage, iteration = state["stage"], state.get("iteration", "?")
    if args.commands is not None:
        return _play_joystick(args, state, path)
    try:
        motions = load_motions(play_config(state, args.envs, 0.0, args.motion))
    except (ConfigError, MotionFormatError) as err:
        hint = "" if args.motion else " (pass --motion DATASET for a motion set found here)"
        raise PlayError(f"{' '.join(str(err).split())}{hint}") from None
    clip = _clip_id(motions, args.clip)
    clip_name, clip_s = motions.clip_names[clip], float(motions.duration_s[clip])
    if not 0 <= args.start < clip_s:
        raise PlayError(f"--start {args.start:g}: clip {clip_name} lasts {clip_s:.2f} s")
    duration = args.duration if args.duration is not None else min(10.0, clip_s - args.start)
    cfg = play_config(state, args.envs, duration, args.motion)
    terrain_arg = args.terrain or (("flat", 0) if stage == "inject" else None)
    if terrain_arg is not None and terrain_arg[1] >= cfg.terrain.num_levels:
        raise PlayError(f"--terrain {terrain_arg[0]}:{terrain_arg[1]}: the terrain has levels "
                        f"0..{cfg.terrain.num_levels - 1}")  # fmt: skip
    where = "floor" if terrain_arg is None else f"{terrain_arg[0]} L{terrain_arg[1]}"
    stem = f"play-{clip_name}-{where.replace(' ', '')}-seed{args.seed}-iter{iteration}"
    outputs = _outputs(args, run_dir_of(path), stem)
    control_dt = float(load_g1_model().opt.timestep) * cfg.env.decimation
    if not args.viewer:  # before any work: a file that cannot be written, no GL context
        try:
            fps = render_stride(control_dt, args.fps)[1]
            for file in (f for files in outputs for f in files):
                check_video(file, fps, args.size)
        except ValueError as err:
            raise PlayError(str(err)) from None
        check_offscreen()

    torch.set_num_threads(1)  # the physics and the GL rasteriser share the cores
    env = build_env(cfg, "inject" if terrain_arg is not None else "pretrain", motions, args.seed)
    tile = None
    if terrain_arg is not None:
        try:
            tile = pick_tile(env.terrain, *terrain_arg, seed=args.seed)
        except ValueError as err:
            raise PlayError(f"--terrain {terrain_arg[0]}:{terrain_arg[1]}: {err}") from None
    _fix_episodes(env, args, clip, round(args.start * motions.fps), tile)
    policy = load_eval_policy(state, env)
    steps = max(1, round(duration / env.dt))
    camera = FollowCamera(distance_m=args.distance, azimuth_deg=args.azimuth)
    titles = [f"{clip_name} | {where} | seed {args.seed + k} | {stage} iter {iteration}"
              for k in range(args.envs)]  # fmt: skip
    threshold = cfg.eval.contact_force_threshold_n
    if args.viewer:
        from pgmt.render.viewer import view_episode

        view_episode(env, policy, steps, titles[0], args.fps, camera, threshold)
        return []
    width, height = args.size
    return render_episodes(env, policy, steps, outputs, titles=titles, width=width,
                           height=height, fps=args.fps, camera=camera,
                           contact_force_threshold_n=threshold)  # fmt: skip


def _play_joystick(args: argparse.Namespace, state: dict, path: Path) -> list:
    """``--commands``: the joystick's route (or the keyboard) instead of a clip."""
    from pgmt.config import ConfigError
    from pgmt.joystick import CommandScript, joystick_video, joystick_viewer
    from pgmt.motion.formats import MotionFormatError
    from pgmt.motion.matching import MatchDatabase
    from pgmt.render.gl import check_offscreen
    from pgmt.render.video import check_video

    keys = args.commands == "keys"
    if keys and not args.viewer:
        raise PlayError("--commands keys drives the robot from the keyboard: add --viewer")
    try:
        script = None if keys else CommandScript.parse(args.commands)
        db = MatchDatabase.from_config(play_config(state, 1, 0.0, args.motion).motion)
    except (ValueError, ConfigError, MotionFormatError) as err:
        raise PlayError(" ".join(str(err).split())) from None
    duration = args.duration or (600.0 if keys else script.times_s[-1] + 4.0)
    if args.viewer:
        joystick_viewer(state, db, duration, args.seed, args.terrain, script)
        return []
    where = "floor" if args.terrain is None else f"{args.terrain[0]}L{args.terrain[1]}"
    stem = f"joystick-{where}-seed{args.seed}-iter{state.get('iteration', '?')}"
    outputs = _outputs(argparse.Namespace(**{**vars(args), "envs": 1}), run_dir_of(path), stem)[0]
    try:  # before any work: a file that cannot be written, no GL context
        for file in outputs:
            check_video(file, args.fps or 50.0, args.size)
    except ValueError as err:
        raise PlayError(str(err)) from None
    check_offscreen()
    width, height = args.size
    try:
        return joystick_video(state, db, script, duration, outputs, args.seed, args.terrain,
                              width=width, height=height, fps=args.fps)  # fmt: skip
    except ValueError as err:  # a terrain without that family or level
        raise PlayError(str(err)) from None


def final_video(checkpoint: Path, seconds: float, out: Path) -> list:
    """A ``seconds``-long 320x240 video of ``checkpoint``'s policy on its motion set's first
    clip (a stage-1 policy on its training floor, a stage-2 one on flat level 0) at ``out``,
    as ``python -m pgmt.play`` makes it; the summaries of `play`."""
    import torch

    argv = [str(checkpoint), "--duration", f"{seconds:g}", "--out", str(out), "--size", "320x240"]
    threads = torch.get_num_threads()
    try:
        return play(build_parser().parse_args(argv))
    finally:
        torch.set_num_threads(threads)  # play renders on one thread; the caller goes on


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # before anything imports MuJoCo: it refuses an unknown MUJOCO_GL with a traceback
    problem = mujoco_gl_problem() or (viewer_problem() if args.viewer else None)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    from pgmt.render.gl import RenderUnavailable
    from pgmt.render.video import VideoDependencyError

    try:
        summaries = play(args)
    except (PlayError, RenderUnavailable, VideoDependencyError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    for s in summaries:
        print(f"env {s.env_id}: {s.status()} -> {', '.join(str(p) for p in s.paths)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
