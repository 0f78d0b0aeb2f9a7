"""CLI: ``python -m pgmt.paper --results DIR --out DIR [--manifest FILE]``."""

from __future__ import annotations

import argparse
import sys

from pgmt.paper import PaperConfig, build


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pgmt.paper", description=__doc__)
    parser.add_argument(
        "--results", default="ablations/results", help="folder of <row>.json result files"
    )
    parser.add_argument("--out", default="paper/build", help="output folder")
    parser.add_argument("--manifest", default="ablations/manifest.yaml", help="row manifest")
    parser.add_argument(
        "--ema-alpha", type=float, default=PaperConfig.ema_alpha, help="critic-figure EMA weight"
    )
    parser.add_argument(
        "--max-iteration",
        type=int,
        default=PaperConfig.max_iteration,
        help="cut critic curves after this PPO iteration (<= 0: keep all)",
    )
    args = parser.parse_args(argv)
    cfg = PaperConfig(
        ema_alpha=args.ema_alpha,
        max_iteration=None if args.max_iteration <= 0 else args.max_iteration,
    )
    for path in build(args.results, args.out, args.manifest, cfg):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
