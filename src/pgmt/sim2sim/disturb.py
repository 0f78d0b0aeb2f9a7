"""Survival and recovery time against impulse: ``python -m pgmt.sim2sim.disturb POLICY.onnx
--motion CLIP [--body pelvis] [--impulses 0,10,20,40] [--directions 0,90,180,270] [--at 2]
[--duration 6] [--out TABLE.json]``.

One episode of the clip per impulse and direction (`pgmt.sim2sim.pushes.Push` on ``--body`` at
``--at`` seconds), the nominal robot otherwise, as ``python -m pgmt.sim2sim`` runs it; prints a
table per impulse: episodes survived (not ended by a failure test within ``--duration``) and
the median recovery time of those that recovered.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from pgmt.render.cli import positive_arg
from pgmt.sim2sim.cli import body_arg, gl_refused


def _floats(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values or any(v < 0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: use a comma list of numbers >= 0")
    return values


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m pgmt.sim2sim.disturb",
                                description=__doc__.split("\n\n")[0])  # fmt: skip
    p.add_argument("policy", help="an exported policy (python -m pgmt.export)")
    p.add_argument("--motion", required=True, help="a clip file (LAFAN1-G1 CSV, npz)")
    p.add_argument("--start", type=float, default=0.0, help="start time in the clip (s)")
    p.add_argument("--duration", type=positive_arg, default=6.0, help="episode length (s)")
    p.add_argument("--body", type=body_arg, default="pelvis",
                   help="the pushed body (pgmt.robot.BODY_NAMES)")  # fmt: skip
    p.add_argument("--impulses", type=_floats, default=[0.0, 10.0, 20.0, 30.0, 40.0],
                   help="impulses to try (N s)")  # fmt: skip
    p.add_argument("--directions", type=_floats, default=[0.0, 90.0, 180.0, 270.0],
                   help="push directions from the robot's heading (deg)")  # fmt: skip
    p.add_argument("--at", type=float, default=2.0, help="push time in the episode (s)")
    p.add_argument("--out", default=None, help="write the table as JSON")
    return p


def sweep(args: argparse.Namespace) -> dict:
    from pgmt.pushes import Push
    from pgmt.sim2sim.run import episode, prepare

    setup = prepare(argparse.Namespace(**vars(args), terrain=None, seed=0, physics_hz=None,
                                       mjcf=None))  # fmt: skip
    rows = []
    for impulse in args.impulses:
        runs = []
        for direction in args.directions:
            push = Push(args.body, impulse, args.at, direction)
            m = episode(setup, pushes=[push])
            runs.append({"direction_deg": direction, "survived": not m["terminated_early"],
                         "end_cause": m["end_cause"],
                         "recovery_s": m["pushes"][0]["recovery_s"]})  # fmt: skip
        back = [r["recovery_s"] for r in runs if r["survived"] and r["recovery_s"] is not None]
        rows.append({
            "impulse_ns": impulse,
            "survived": sum(r["survived"] for r in runs),
            "episodes": len(runs),
            "recovery_s_median": float(np.median(back)) if back else None,
            "runs": runs,
        })  # fmt: skip
    return {**setup.describe, "body": args.body, "at_s": args.at, "rows": rows}


def main(argv: list[str] | None = None) -> int:
    if gl_refused():  # first: parsing --body and --push already loads MuJoCo
        return 2
    args = build_parser().parse_args(argv)
    from pgmt.sim2sim.run import carried_out

    table = carried_out(lambda: sweep(args))
    if table is None:
        return 2
    if args.out:
        Path(args.out).write_text(json.dumps(table, indent=2) + "\n")
    print(f"{table['clip']} from {table['start_s']:g} s, pushes on {args.body} at {args.at:g} s")
    print("| impulse (N s) | survived | median recovery (s) |")
    print("|---|---|---|")
    for r in table["rows"]:
        back = "-" if r["recovery_s_median"] is None else f"{r['recovery_s_median']:.2f}"
        print(f"| {r['impulse_ns']:g} | {r['survived']}/{r['episodes']} | {back} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
