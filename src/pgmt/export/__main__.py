"""Command line: ``python -m pgmt.export --checkpoint PATH --out policy.onnx``.

Writes the checkpoint's acting policy (observation normaliser + the actor's mean action) as
one ONNX graph with its deployment metadata inside, the same metadata as ``policy.json``
beside it, then runs the graph with onnxruntime against the torch policy on observations
sampled at the normaliser's scale (``--check-samples 0`` skips that). Prints one summary line
per file and the check's largest action difference. Bad input (no such file, not a pgmt
training checkpoint, an unwritable ``--out``) exits with status 2 and a one-line reason; a
check that fails exits with status 1.
"""

from __future__ import annotations

import argparse
import sys

from pgmt.export.onnx_io import OPSET


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m pgmt.export",
        description=__doc__.split("\n\n")[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--checkpoint",
        required=True,
        metavar="PATH",
        help="training checkpoint (RUN/checkpoints/iter_*.pt), stage 1 or 2",
    )
    parser.add_argument(
        "--out",
        required=True,
        metavar="FILE.onnx",
        help="ONNX file to write; the metadata JSON goes beside it (.json)",
    )
    parser.add_argument(
        "--opset", type=int, default=OPSET, help=f"ONNX opset (default {OPSET}; at least 17)"
    )
    parser.add_argument("--check-samples", type=int, default=256, metavar="N",
                        help="observations to compare onnxruntime and torch on (0: no check; "
                        "default 256)")  # fmt: skip
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from pgmt.export import ParityError, export_checkpoint

    if args.check_samples < 0:
        print(f"error: --check-samples {args.check_samples}: use 0 or more", file=sys.stderr)
        return 2
    try:
        result = export_checkpoint(args.checkpoint, args.out, opset=args.opset,
                                   check_samples=args.check_samples)  # fmt: skip
    except (ValueError, ImportError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except ParityError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    meta = result.metadata
    ckpt = meta["checkpoint"]
    inputs = ", ".join(f"{n} {shape}" for n, shape in meta["inputs"].items())
    size_kib = result.onnx_path.stat().st_size / 1024
    print(f"{result.onnx_path}: {size_kib:.0f} KiB, stage {ckpt['stage']} iteration "
          f"{ckpt['iteration']}, opset {meta['exporter']['opset']}; inputs {inputs}; "
          f"output action {meta['outputs']['action']}")  # fmt: skip
    print(f"{result.json_path}: deployment metadata (also in the ONNX file's metadata_props)")
    if result.max_abs_diff is None:
        print("not checked against torch (--check-samples 0)")
    else:
        print(f"onnxruntime vs torch on {result.check_samples} sampled observations: max "
              f"|action difference| {result.max_abs_diff:.2e}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
