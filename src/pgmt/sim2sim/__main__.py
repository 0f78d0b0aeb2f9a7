"""Run an exported policy in plain MuJoCo, the way a deployment runs it: ``python -m
pgmt.sim2sim POLICY.onnx --motion CLIP [--start S] [--duration S] [--terrain FAMILY:LEVEL]
[--physics-hz HZ] [--mjcf G1.xml] [--push BODY:NS@S] [--video OUT.mp4] [--out RESULT.json]``.

numpy, MuJoCo and onnxruntime only (no torch): one robot, observations built from its IMU
and joint encoders and the file's metadata, the clip read and processed by `pgmt.motion`, and
evaluation's terminations and metrics (completion, body position and orientation error, joint
RMSE, contact F1). The robot starts on the clip's frame at ``--start`` with nothing perturbed
(no noise, delay, pushes or changed masses: the nominal robot). ``--physics-hz 1000`` steps the
physics at 1 kHz under the same 50 Hz policy; ``--mjcf`` swaps in another model of the G1 (a
mesh model, say) to show the gap between models; ``--push`` kicks a body during the episode
(`pgmt.sim2sim.pushes`; ``python -m pgmt.sim2sim.disturb`` sweeps impulses).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pgmt.render.cli import positive_arg, size_arg, tile_arg
from pgmt.sim2sim.cli import gl_refused, push_arg


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m pgmt.sim2sim",
                                description=__doc__.split("\n\n")[0])  # fmt: skip
    p.add_argument("policy", help="an exported policy (python -m pgmt.export ... --out X.onnx)")
    p.add_argument(
        "--motion",
        required=True,
        help="a clip file pgmt reads (LAFAN1-G1 CSV, BeyondMimic or holosoma npz)",
    )
    p.add_argument("--start", type=float, default=0.0, help="start time in the clip (s)")
    p.add_argument("--duration", type=positive_arg, default=None,
                   help="episode length (s; default: the clip from --start; longer holds "
                   "the clip's last frame)")  # fmt: skip
    p.add_argument("--terrain", type=tile_arg, default=None, metavar="FAMILY:LEVEL",
                   help="run on a tile of the policy's training terrain, e.g. stairs:5 "
                   "(default: a floor plane)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="terrain seed (with --terrain)")
    p.add_argument("--physics-hz", type=positive_arg, default=None,
                   help="physics rate (default: the exported one, 200 Hz); the policy keeps "
                   "its control rate")  # fmt: skip
    p.add_argument("--mjcf", default=None, help="another G1 model (default: pgmt's MJCF)")
    p.add_argument(
        "--contact-threshold",
        type=positive_arg,
        default=5.0,
        help="foot contact-force norm (N) that counts as contact (evaluation's)",
    )
    p.add_argument("--video", default=None, help="write the episode as a video (.mp4 or .gif)")
    p.add_argument(
        "--size",
        type=size_arg,
        default=(640, 480),
        metavar="WxH",
        help="video frame size in pixels (default 640x480)",
    )
    p.add_argument("--push", type=push_arg, action="append", default=None,
                   metavar="BODY:NS@S[:DEG]",
                   help="an impulse (N s) on a body at a time (s), DEG from the robot's heading "
                   "(0 forward, 90 left), e.g. pelvis:30@2:90; repeatable")  # fmt: skip
    p.add_argument("--out", default=None, help="write the result as JSON")
    return p


def main(argv: list[str] | None = None) -> int:
    if gl_refused():  # first: parsing --body and --push already loads MuJoCo
        return 2
    args = build_parser().parse_args(argv)
    from pgmt.sim2sim.run import carried_out, run

    result = carried_out(lambda: run(args))
    if result is None:
        return 2
    text = json.dumps(result, indent=2)
    if args.out:
        Path(args.out).write_text(text + "\n")
    m = result["metrics"]
    f1 = "n/a" if m["contact_f1"] is None else f"{m['contact_f1']:.3f}"
    print(f"{result['clip']} from {result['start_s']:g} s, {result['duration_s']:g} s on "
          f"{result['ground']} ({result['model']}, physics {result['physics_hz']:g} Hz): "
          f"{'completed' if m['completed'] else 'ended by ' + str(m['end_cause'])} after "
          f"{m['length_steps']}/{m['horizon_steps']} steps; body pos error "
          f"{m['body_pos_err_m'] * 100:.1f} cm, ori {m['body_ori_err_deg']:.1f} deg, joint RMSE "
          f"{m['joint_rmse_rad']:.3f} rad, contact F1 {f1}")  # fmt: skip
    for push in m.get("pushes", []):
        back = push["recovery_s"]
        print(f"  push {push['impulse_ns']:g} N s on {push['body']} at {push['at_s']:g} s: "
              + ("not recovered" if back is None else f"recovered in {back:.2f} s"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
