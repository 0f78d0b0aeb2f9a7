"""``python -m pgmt.bench sim``: steps/s of `pgmt.sim` on the G1 standing on flat ground.

One timed loop of ``--steps`` control steps (each ``decimation`` physics substeps) with fixed
default-pose targets, reading every read-out after each step (as an env would). At the default
gains the G1 tips over and lies on the floor (more contacts); ``--gain-scale 8`` keeps it up. The first
step (mjwarp: kernel compilation, CUDA graph capture) is timed apart as ``first_step_s``;
``--warmup`` more steps run untimed before the loop.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import mujoco
import torch

from pgmt import robot
from pgmt.sim import BACKENDS, build_scene, default_state, make_sim


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--backend", choices=BACKENDS, default="mujoco")
    parser.add_argument("--worlds", type=int, default=64, help="number of worlds N")
    parser.add_argument("--steps", type=int, default=200, help="timed control steps")
    parser.add_argument("--warmup", type=int, default=5, help="untimed control steps first")
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    parser.add_argument("--decimation", type=int, default=robot.CONTROL_DECIMATION,
                        help="physics steps per control step")  # fmt: skip
    parser.add_argument("--nthread", type=int, default=0, help="mujoco: threads (0: all cores)")
    parser.add_argument("--nconmax", type=int, default=48, help="mjwarp: contacts per world")
    parser.add_argument("--njmax", type=int, default=192, help="mjwarp: constraints per world")
    parser.add_argument("--no-cuda-graph", action="store_true", help="mjwarp: no graph capture")
    parser.add_argument(
        "--gain-scale",
        type=float,
        default=1.0,
        help="scale all PD gains (the G1 falls over at 1.0 within ~1.5 s; 8.0 keeps it standing)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object instead")


def cpu_name() -> str:
    """CPU model from /proc/cpuinfo (Linux), else `platform.processor()`."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine_name(device: str) -> str:
    cpu = f"{cpu_name()} ({torch.get_num_threads()} torch threads)"
    if device == "cuda" and torch.cuda.is_available():
        return f"{torch.cuda.get_device_name()} / {cpu}"
    return cpu


def _sync(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


READOUTS = (
    "qpos",
    "qvel",
    "body_pos_w",
    "body_quat_w",
    "body_lin_vel_w",
    "body_ang_vel_w",
    "foot_contact_force_w",
)


def _read_all(sim) -> None:
    """Touch every read-out, as an env building observations does."""
    for name in READOUTS:
        getattr(sim, name)


def measure(args: argparse.Namespace) -> dict[str, object]:
    """Build, warm up and time the sim; return the result record."""
    model = build_scene()
    t0 = time.perf_counter()
    sim = make_sim(
        args.backend,
        model,
        args.worlds,
        device=args.device,
        decimation=args.decimation,
        nthread=args.nthread,
        nconmax=args.nconmax,
        njmax=args.njmax,
        use_cuda_graph=not args.no_cuda_graph,
    )
    _sync(args.device)
    build_s = time.perf_counter() - t0
    ids = torch.arange(args.worlds, device=sim.device)
    qpos, qvel = default_state(args.worlds, sim.device)
    n = args.worlds
    kp, kd = sim.default_kp.repeat(n, 1), sim.default_kd.repeat(n, 1)
    sim.set_actuator_gains(ids, args.gain_scale * kp, args.gain_scale * kd)
    sim.reset(ids, qpos, qvel)
    targets = qpos[:, 7:].clone()
    t0 = time.perf_counter()
    sim.step(targets)
    _read_all(sim)
    _sync(args.device)
    first_step_s = time.perf_counter() - t0
    for _ in range(args.warmup):
        sim.step(targets)
        _read_all(sim)
    _sync(args.device)
    t0 = time.perf_counter()
    for _ in range(args.steps):
        sim.step(targets)
        _read_all(sim)
    _sync(args.device)
    elapsed = time.perf_counter() - t0
    env_steps = args.steps * args.worlds
    return {
        "benchmark": "sim",
        "backend": args.backend,
        "device": str(sim.device),
        "worlds": args.worlds,
        "decimation": args.decimation,
        "steps": args.steps,
        "gain_scale": args.gain_scale,
        "physics_steps_per_s": env_steps * args.decimation / elapsed,
        "env_steps_per_s": env_steps / elapsed,
        "elapsed_s": elapsed,
        "build_s": build_s,
        "first_step_s": first_step_s,
        "nthread": getattr(sim, "nthread", None),
        "cuda_graph": bool(getattr(sim, "use_cuda_graph", False)),
        "machine": machine_name(args.device),
        "torch": torch.__version__,
        "mujoco": mujoco.__version__,
        "mujoco_warp": _version("mujoco_warp"),
        "warp": _version("warp-lang"),
        "final_pelvis_z_mean": float(sim.qpos[:, 2].mean()),
    }


def _version(dist: str) -> str | None:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def format_table(result: dict[str, object]) -> str:
    rows = []
    for key, value in result.items():
        text = f"{value:,.1f}" if isinstance(value, float) and key.endswith("_per_s") else value
        if isinstance(value, float) and not key.endswith("_per_s"):
            text = f"{value:.3f}"
        rows.append((key, str(text)))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def run(args: argparse.Namespace) -> int:
    if args.worlds < 1 or args.steps < 1 or args.warmup < 0:
        raise SystemExit("--worlds and --steps must be >= 1, --warmup >= 0")
    result = measure(args)
    print(json.dumps(result) if args.json else format_table(result))
    return 0
