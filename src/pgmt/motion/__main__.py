"""Command line: ``python -m pgmt.motion import PATH... --out DIR`` and
``python -m pgmt.motion show CLIP --out FILE.png``.

``import`` converts every motion file of the given dataset specs (files, folders, globs, list
files, ``builtin``) to the processed npz form, writes ``DIR/<source stem>.npz`` per clip and
prints one row per clip. ``show`` plots a clip: a processed npz, any motion file, or
``builtin:NAME``.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from pgmt.motion.config import MotionConfig
from pgmt.motion.formats import MotionFormatError, MotionWarning, resolve_dataset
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


def cmd_import(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from pgmt.motion.builtin import builtin_clips
    from pgmt.motion.cache import load_clip, save_processed

    cfg = _config(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        entries = resolve_dataset(list(args.paths))
    except MotionFormatError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    rows: list[list[str]] = []
    details: list[str] = []
    failed = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MotionWarning)  # collected per clip, shown in the table
        for entry in tqdm(entries, desc="importing", unit="file", file=sys.stderr):
            try:
                clips = builtin_clips(cfg) if entry == "builtin" else [load_clip(entry, cfg)]
            except MotionFormatError as err:
                failed += 1
                rows.append([Path(entry).stem, "-", "-", "-", "-", "-", f"ERROR: {err}"])
                continue
            for clip in clips:
                save_processed(out / f"{clip.name}.npz", clip)
                rows.append(_describe(clip))
                details += [f"{clip.name}: {w}" for w in clip.warnings]
    print(_row(HEADER, WIDTHS))
    for r in rows:
        print(_row(r, WIDTHS))
    if details:
        print("\nwarnings:")
        for d in details:
            print(f"  {d}")
    print(
        f"\n{len(rows) - failed} clip(s) written to {out}"
        + (f", {failed} failed" if failed else "")
    )
    return 1 if failed else 0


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
    except MotionFormatError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    path = plot_clip(clip, args.out)
    print(_row(HEADER, WIDTHS))
    print(_row(_describe(clip), WIDTHS))
    print(f"plot written to {path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m pgmt.motion", description=__doc__.split("\n\n")[0]
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name, helptext in (
        ("import", "convert motion files to processed npz"),
        ("show", "plot one clip"),
    ):
        p = sub.add_parser(name, help=helptext)
        if name == "import":
            p.add_argument(
                "paths", nargs="+", help="files, folders, globs, .txt lists or 'builtin'"
            )
            p.add_argument("--out", required=True, help="output folder (DIR/<stem>.npz per clip)")
        else:
            p.add_argument("clip", help="processed npz, motion file, or builtin:NAME")
            p.add_argument("--out", required=True, help="PNG file to write")
        p.add_argument("--fps", type=float, default=50.0, help="output frame rate (Hz)")
        p.add_argument(
            "--max-frames", type=int, default=None, help="import at most N source frames"
        )
        p.add_argument("--tag", default=None, help="behaviour tag for every imported clip")
        p.add_argument("--cache-dir", default=None, help="processing cache folder")
    args = parser.parse_args(argv)
    return cmd_import(args) if args.command == "import" else cmd_show(args)


if __name__ == "__main__":
    sys.exit(main())
