"""``python -m pgmt.rl.weights CHECKPOINT OUT``: the weights-only copy of a checkpoint
(`pgmt.rl.checkpoint.write_weights_only`), what a finished row keeps for evaluation, play and
export."""

from __future__ import annotations

import argparse
from pathlib import Path

from pgmt.rl.checkpoint import write_weights_only


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m pgmt.rl.weights",
        description="Write the weights-only copy of a checkpoint (evaluation, play, export).",
    )
    parser.add_argument("checkpoint", type=Path, help="a full checkpoint (iter_N.pt)")
    parser.add_argument("out", type=Path, help="the weights-only file to write")
    args = parser.parse_args(argv)
    try:
        out = write_weights_only(args.checkpoint, args.out)
    except (OSError, ValueError) as err:
        parser.exit(2, f"error: {err}\n")
    mb = out.stat().st_size / 1e6
    print(f"{out}: {mb:.1f} MB (from {args.checkpoint.stat().st_size / 1e6:.1f})")


if __name__ == "__main__":
    main()
