"""Command line: ``python -m pgmt.motion import PATH... --out DIR``,
``python -m pgmt.motion show CLIP --out FILE.png``,
``python -m pgmt.motion replay CLIP --out FILE.mp4 [--terrain FAMILY:LEVEL]`` and
``python -m pgmt.motion match-db DATASET... --out FILE.npz [--from-tag locomotion]``.

``import`` converts every motion file of the given dataset specs (files, folders, globs, list
files, ``builtin``) to the processed npz form, writes ``DIR/<source stem>.npz`` per clip and
prints one row per clip. Inputs with the same stem (``a/walk.csv b/walk.csv``) get distinct
names in input order: ``walk``, ``walk-2``, ``walk-3``, ... (the clip's name too; the table's
warnings say which file was renamed). A bad file does not stop the import: its row says
``ERROR``, the failures are listed after the table and the exit status is 1. Bad options
(``--fps``, ``--max-frames``, an unwritable ``--out`` or ``--cache-dir``) are refused before
any work (exit status 2). ``show`` plots a clip: a processed npz, any motion file, or
``builtin:NAME``. ``replay`` renders such a clip kinematically on the robot to a video (MP4:
``pip install 'pgmt[video]'``; GIF: Pillow), a sole turning green where the clip labels that
foot in contact; ``--terrain stairs:5`` places it on a tile of the default terrain as a stage-2
episode places its reference (orange: a label the env drops there), ``--viewer`` shows it in
MuJoCo's viewer instead. Rendering offscreen needs ``MUJOCO_GL=egl`` (or ``osmesa``) without a
display. ``match-db`` builds the motion-matching database (`pgmt.motion.matching`) of the
dataset's clips tagged ``--from-tag``, for ``python -m pgmt.joystick --db FILE.npz``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import warnings
from dataclasses import replace
from pathlib import Path

from pgmt.motion.config import MotionConfig, check_fps
from pgmt.motion.formats import BAD_FILE_ERRORS, MotionFormatError, MotionWarning, resolve_dataset
from pgmt.motion.process import ProcessedClip


def _config(args: argparse.Namespace) -> MotionConfig:
    return MotionConfig(
        fps=args.fps, max_frames=args.max_frames, tag=args.tag, cache_dir=args.cache_dir
    )


def _row(cols: list[str], widths: list[int]) -> str:
    return "  ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True))


HEADER = ["name", "format", "frames", "duration_s", "fps_in->out", "tag", "warnings"]
WIDTHS = [24, 16, 7, 10, 12, 11, 0]


def _describe(clip: ProcessedClip) -> list[str]:
    warn = f"{len(clip.warnings)}: {clip.warnings[0][:90]}" if clip.warnings else "-"
    return [
        clip.name, clip.source_format, str(clip.num_frames), f"{clip.duration_s:.2f}",
        f"{clip.fps_in:g}->{clip.fps:g}", clip.tag, warn,
    ]  # fmt: skip


def _one_line(entry: str, err: BaseException) -> str:
    """The reason a file failed, on one line (the file name not repeated; numpy's own errors
    keep their type name)."""
    text = " ".join(str(err).split())
    if not isinstance(err, MotionFormatError):
        text = f"{type(err).__name__}: {text}"
    return text.removeprefix(f"{entry}: ")


def _unique_name(name: str, taken: set[str]) -> str:
    """``name``, or ``name-2``, ``name-3``, ... when already taken (case-insensitively: the
    output folder may be on a case-insensitive file system); the result is added to ``taken``."""
    out, n = name, 1
    while out.lower() in taken:
        n += 1
        out = f"{name}-{n}"
    taken.add(out.lower())
    return out


def _unwritable(path: Path, flag: str) -> str | None:
    """Why ``path`` cannot be a folder to write into (created if missing), or None."""
    if path.exists() and not path.is_dir():
        return f"{flag} {path}: is a file, not a folder; choose a folder to write into"
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as err:
        reason = err.strerror or str(err)
        return f"{flag} {path}: cannot write there ({reason}); choose a writable folder"
    return None


def cmd_import(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from pgmt.motion.builtin import builtin_clips
    from pgmt.motion.cache import load_clip, save_processed

    cfg = _config(args)
    out = Path(args.out)
    try:
        entries = resolve_dataset(list(args.paths))
    except MotionFormatError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    for folder, flag in ((out, "--out"), (cfg.resolved_cache_dir(), "--cache-dir")):
        problem = _unwritable(folder, flag)
        if problem:
            print(f"error: {problem}", file=sys.stderr)
            return 2
    rows: list[list[str]] = []
    details: list[str] = []
    failures: list[str] = []
    taken: set[str] = set()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MotionWarning)  # collected per clip, shown in the table
        for entry in tqdm(entries, desc="importing", unit="file", file=sys.stderr):
            try:
                clips = builtin_clips(cfg) if entry == "builtin" else [load_clip(entry, cfg)]
            except BAD_FILE_ERRORS as err:  # a bad file: report it, go on with the others
                reason = _one_line(entry, err)
                failures.append(f"{entry}: {reason}")
                rows.append([Path(entry).stem, "-", "-", "-", "-", "-", f"ERROR: {reason}"])
                continue
            for clip in clips:
                name = _unique_name(clip.name, taken)
                if name != clip.name:
                    details.append(
                        f"{name}: renamed from {clip.name} ({entry}): another input has that stem"
                    )
                    clip = replace(clip, name=name)
                try:
                    save_processed(out / f"{name}.npz", clip)
                except OSError as err:  # e.g. the disk filled up: the other clips may still fit
                    failures.append(f"{out / name}.npz: {_one_line(entry, err)}")
                    rows.append([name, "-", "-", "-", "-", "-", "ERROR: not written"])
                    continue
                rows.append(_describe(clip))
                details += [f"{name}: {w}" for w in clip.warnings]
    print(_row(HEADER, WIDTHS))
    for r in rows:
        print(_row(r, WIDTHS))
    if details:
        print("\nwarnings:")
        for d in details:
            print(f"  {d}")
    if failures:
        print(f"\nfailed ({len(failures)}):")
        for f in failures:
            print(f"  {f}")
    print(
        f"\n{len(rows) - len(failures)} clip(s) written to {out}"
        + (f", {len(failures)} failed" if failures else "")
    )
    return 1 if failures else 0


def _load_any(spec: str, cfg: MotionConfig) -> ProcessedClip:
    from pgmt.motion.cache import load_clip, load_processed

    if spec.startswith("builtin:"):
        from pgmt.motion.builtin import builtin_clips

        name = spec.split(":", 1)[1]
        for c in builtin_clips(cfg):
            if c.name == name:
                return c
        raise MotionFormatError(f"{spec}: no built-in clip named {name!r}")
    try:
        return load_processed(spec)
    except (MotionFormatError, OSError, ValueError, KeyError):
        return load_clip(spec, cfg)


def cmd_show(args: argparse.Namespace) -> int:
    from pgmt.motion.plot import plot_clip

    try:
        clip = _load_any(args.clip, _config(args))
    except BAD_FILE_ERRORS as err:
        print(f"error: {args.clip}: {_one_line(args.clip, err)}", file=sys.stderr)
        return 2
    path = plot_clip(clip, args.out)
    print(_row(HEADER, WIDTHS))
    print(_row(_describe(clip), WIDTHS))
    print(f"plot written to {path}")
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from pgmt.render.clip import clip_decors, clip_scene, frame_range, render_clip
    from pgmt.render.gl import RenderUnavailable, check_offscreen, viewer_problem
    from pgmt.render.renderer import FollowCamera
    from pgmt.render.video import VideoDependencyError, check_video

    try:  # before any work: no display for the viewer, a file it cannot write, no GL
        if args.viewer and viewer_problem():
            raise RenderUnavailable(viewer_problem())
        if not args.viewer:
            check_video(args.out, args.fps, args.size)
            check_offscreen()
    except (ValueError, RenderUnavailable) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    try:
        clip = _load_any(args.clip, _config(args))
    except BAD_FILE_ERRORS as err:
        print(f"error: {args.clip}: {_one_line(args.clip, err)}", file=sys.stderr)
        return 2
    terrain = tile = None
    camera = FollowCamera(distance_m=args.distance, azimuth_deg=args.azimuth)
    width, height = args.size
    try:
        frames = frame_range(clip, args.start, args.duration)
        if not args.viewer:  # a processed npz keeps its own rate
            check_video(args.out, clip.fps, args.size)
        if args.terrain is not None:
            from pgmt.render.tiles import pick_tile
            from pgmt.terrain import TerrainConfig, generate_terrain

            terrain = generate_terrain(TerrainConfig(), seed=args.seed)
            tile = pick_tile(terrain, *args.terrain, seed=args.seed)
        if args.viewer:
            from pgmt.render.viewer import show_frames

            model, shift = clip_scene(clip, frames, terrain, tile, width, height, args.seed)
            show_frames(model, clip_decors(clip, frames, terrain, shift), clip.fps, camera)
            return 0
        path, count = render_clip(clip, args.out, terrain, tile, args.start, args.duration,
                                  None, width, height, camera, args.seed)  # fmt: skip
    except (ValueError, RenderUnavailable, VideoDependencyError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(_row(HEADER, WIDTHS))
    print(_row(_describe(clip), WIDTHS))
    print(f"video written to {path} ({count} frames at {clip.fps:g} fps)")
    return 0


def _fps_arg(text: str) -> float:
    """``--fps``: a finite frame rate within `FPS_RANGE_HZ` (argparse reports the error)."""
    try:
        return check_fps(text, "--fps")
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err).replace("--fps=", "", 1)) from err


def _max_frames_arg(text: str) -> int:
    """``--max-frames``: an integer of at least 2 (a clip needs two frames)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 2:
        raise argparse.ArgumentTypeError(f"{text!r}: use an integer >= 2 (a clip needs 2 frames)")
    return value


def _replay_arguments(p: argparse.ArgumentParser) -> None:
    from pgmt.render.cli import add_view_arguments, positive_arg, tile_arg

    p.add_argument("clip", help="processed npz, motion file, or builtin:NAME")
    p.add_argument("--out", default=None, help="video file to write (.mp4 or .gif)")
    p.add_argument(
        "--terrain",
        type=tile_arg,
        default=None,
        metavar="FAMILY:LEVEL",
        help="place the clip on a tile of the default terrain, e.g. stairs:5",
    )
    p.add_argument("--seed", type=int, default=0, help="terrain and placement seed")
    p.add_argument("--start", type=float, default=0.0, help="start time in the clip (s)")
    p.add_argument(
        "--duration",
        type=positive_arg,
        default=None,
        help="seconds to show (default: to the clip's end)",
    )
    add_view_arguments(p, "show the clip in MuJoCo's viewer instead (needs a display)")


def cmd_match_db(args: argparse.Namespace) -> int:
    from pgmt.motion.matching import MatchDatabase

    cfg = replace(_config(args), dataset=list(args.paths))
    try:
        db = MatchDatabase.from_config(cfg, args.from_tag)
        out = db.save(args.out)
    except (MotionFormatError, ValueError, OSError) as err:
        print(f"match-db: {err} (give --from-tag, or --tag to tag every clip)", file=sys.stderr)
        return 2
    print(f"{out}: {db.num_candidates} candidate frames of {len(db.clip_names)} clips "
          f"({', '.join(db.clip_names[:6])}{', ...' if len(db.clip_names) > 6 else ''})")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m pgmt.motion", description=__doc__.split("\n\n")[0]
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name, helptext in (
        ("import", "convert motion files to processed npz"),
        ("show", "plot one clip"),
        ("replay", "render one clip on the robot to a video, foot contacts coloured"),
        ("match-db", "the motion-matching database of a dataset's locomotion clips"),
    ):
        p = sub.add_parser(name, help=helptext)
        if name == "import":
            p.add_argument(
                "paths", nargs="+", help="files, folders, globs, .txt lists or 'builtin'"
            )
            p.add_argument(
                "--out",
                required=True,
                help="output folder: DIR/<stem>.npz per clip; a repeated stem gets -2, -3, ...",
            )
        elif name == "match-db":
            p.add_argument("paths", nargs="+", help="dataset specs: 'builtin', files, folders")
            p.add_argument("--out", required=True, help="the database file (.npz)")
            p.add_argument("--from-tag", default="locomotion",
                           help="use the clips of this behaviour tag (default locomotion)")  # fmt: skip
        elif name == "show":
            p.add_argument("clip", help="processed npz, motion file, or builtin:NAME")
            p.add_argument("--out", required=True, help="PNG file to write")
        else:
            _replay_arguments(p)
        fps_help = "output frame rate (Hz, 1..1000)"
        if name == "replay":
            fps_help = "clip frame rate, the video's too (Hz, 1..1000; a GIF: at most 50)"
        p.add_argument("--fps", type=_fps_arg, default=50.0, help=fps_help)
        p.add_argument(
            "--max-frames",
            type=_max_frames_arg,
            default=None,
            help="import at most N (>= 2) source frames",
        )
        p.add_argument("--tag", default=None, help="behaviour tag for every imported clip")
        p.add_argument("--cache-dir", default=None, help="processing cache folder")
    args = parser.parse_args(argv)
    if args.command == "replay" and args.out is None and not args.viewer:
        parser.error("replay needs --out FILE.mp4 (or .gif), or --viewer")
    commands = {"import": cmd_import, "show": cmd_show, "replay": cmd_replay,
                "match-db": cmd_match_db}  # fmt: skip
    return commands[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
