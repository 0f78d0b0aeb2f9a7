"""``python -m pgmt.envs recovery-pool --out FILE``: build the offline pool of post-fall states."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pgmt.envs", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("recovery-pool", help="simulate collapses and save the fallen states (npz)")
    p.add_argument(
        "--out", required=True, help="output npz file (arrays qpos [P, 36], qvel [P, 35])"
    )
    p.add_argument("--worlds", type=int, default=64, help="worlds simulated per round")
    p.add_argument("--rounds", type=int, default=4, help="rounds of pushes and collapses")
    p.add_argument("--duration", type=float, default=3.0, help="seconds of falling per round")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-pelvis-height", type=float, default=0.45,
                   help="keep end states with the pelvis below this (m)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.command == "recovery-pool":
        from pgmt.envs.recovery import build_recovery_pool

        if args.worlds < 1 or args.rounds < 1 or args.duration <= 0:
            parser.error("--worlds and --rounds must be >= 1 and --duration > 0")
        pool = build_recovery_pool(
            num_worlds=args.worlds, rounds=args.rounds, duration_s=args.duration, seed=args.seed,
            max_pelvis_height=args.max_pelvis_height,
        )  # fmt: skip
        path = pool.save(args.out)
        print(f"recovery pool: {len(pool)} fallen states of {args.worlds * args.rounds} -> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
