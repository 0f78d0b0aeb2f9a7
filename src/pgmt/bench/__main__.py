"""``python -m pgmt.bench SUBCOMMAND [options]``: dispatch to one benchmark module.

A subcommand is a module ``pgmt.bench.<name>`` with ``add_arguments(parser)`` and
``run(args) -> int``; register it in `SUBCOMMANDS`.
"""

from __future__ import annotations

import argparse
import importlib
import sys

SUBCOMMANDS: dict[str, str] = {
    "sim": "raw batched physics throughput of pgmt.sim (physics and env steps/s)",
    "env": "TrackingEnv env-steps/s (observations and rewards) against the raw simulator",
    "scale": "one table over scenes and world counts: raw physics, TrackingEnv and PPO "
    "env-steps/s, s/iteration and GPU memory, with the targets",
    "scaling": "data-parallel scaling from training runs on 1 and G GPUs: env-steps/s per "
    "GPU, efficiency, s/iteration, peak memory per GPU, parameter spread across ranks",
    "memory": "where the card's memory goes while the PPO trainer is built and runs: device "
    "used, torch, warp's pool, what is outside both, the driver's local-memory reserve",
    "policy": "one PPO minibatch through the stage-1/stage-2 policy: forward and "
    "forward+backward time, memory saved for the backward pass",
    "terrain": "G1 step cost on the full terrain against a flat floor (C MuJoCo, mujoco-warp)",
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pgmt.bench", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="SUBCOMMAND")
    modules = {}
    for name, help_text in SUBCOMMANDS.items():
        module = importlib.import_module(f"pgmt.bench.{name}")
        modules[name] = module
        module.add_arguments(sub.add_parser(name, help=help_text, description=help_text))
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # the command line, for reports
    return int(modules[args.command].run(args))


if __name__ == "__main__":
    sys.exit(main())
