"""``python -m pgmt.bench env``: env-steps/s of ``TrackingEnv`` against the raw simulator.

Both run the same scene (the G1 on flat ground, or the stage-2 terrain) with the same number of
worlds, interleaved in ``--repeats`` blocks of ``--steps`` control steps so that load changes
on a shared machine hit both alike; each side's fastest block counts. The env side is a full
``step_and_maybe_reset`` with observations, rewards, terminations and auto-resets (zero
actions: the default pose; ``--gain-scale 8`` keeps the G1 standing, as in ``bench sim``); the
raw side is ``sim.step`` plus every read-out. ``ratio`` = env time / raw time per step, from
process CPU time (robust to other load on a shared machine); ``wall_ratio`` from wall time;
``overhead_ratio`` = env time / the env's own ``sim.step`` time (its worlds' physics may cost
more than the raw side's: fallen robots make more contacts); ``wrapped_ratio`` = env time / (the
env's own ``sim.step`` time + the raw side's read-out time): the env against the raw physics of
its own worlds' states.
``--profile STEPS`` adds `pgmt.bench.profile`'s summary of that many env steps (on CUDA: device
busy time against wall time, and the kernels that take it). ``--count-ops STEPS`` adds
`pgmt.bench.opcount`'s count of the torch ops a step dispatches; with ``--sync-free`` the CPU
env takes the CUDA path, so the count is the CUDA step's without a GPU; with ``--compile`` the
compiled parts are counted eagerly under ``compiled:`` labels, and the rest is what the compiled
step still launches op by op.
By default both sides run single-threaded (``--nthread 1``, one torch thread), so CPU time and
wall time measure the same work; ``--nthread 0`` uses every core for the physics.
"""

from __future__ import annotations

import argparse
import json
import time

import torch


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--backend", choices=("mujoco", "mjwarp"), default="mujoco")
    parser.add_argument("--worlds", type=int, default=64, help="number of worlds N")
    parser.add_argument("--steps", type=int, default=100, help="control steps per timed block")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved blocks per side")
    parser.add_argument("--warmup", type=int, default=10, help="untimed steps first")
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    parser.add_argument("--stage", default="pretrain", choices=("pretrain", "inject"))
    parser.add_argument("--gain-scale", type=float, default=8.0,
                        help="PD gain factor on both sides (8: the G1 stands at zero action)")  # fmt: skip
    parser.add_argument("--no-randomization", action="store_true")
    parser.add_argument("--cuda-graphs", action=argparse.BooleanOptionalAction, default=True,
                        help="capture the env step in CUDA graphs (EnvConfig.cuda_graphs); CUDA only")  # fmt: skip
    parser.add_argument("--compile", action="store_true",
                        help="torch.compile the env's tensor work (EnvConfig.compile); the "
                        "compile happens in the first warm-up step")  # fmt: skip
    parser.add_argument("--motions", choices=("synthetic", "builtin"), default="synthetic",
                        help="two 2-min synthetic clips (few resets) or the built-in set "
                        "(5-9 s clips: an auto-reset every few seconds per env)")  # fmt: skip
    parser.add_argument("--nthread", type=int, default=1, help="mujoco threads (0: all cores)")
    parser.add_argument("--torch-threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--profile", type=int, default=0, metavar="STEPS",
                        help="also profile this many env steps (pgmt.bench.profile: CUDA "
                        "kernel time against wall time, or CPU ops)")  # fmt: skip
    parser.add_argument("--trace", help="with --profile: write a Chrome trace to this file")
    parser.add_argument("--count-ops", type=int, default=0, metavar="STEPS",
                        help="also count the torch ops of this many env steps, by segment and "
                        "source (pgmt.bench.opcount; on CUDA needs --no-cuda-graphs)")  # fmt: skip
    parser.add_argument("--sync-free", action="store_true",
                        help="CPU: run the env on the CUDA code path (masks over all envs, "
                        "env.sync_free) for the timing and the op count")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def bench_motions(kind: str, device: str | torch.device):
    """The benchmark's motions: ``synthetic`` (two 2-min clips: standing and a slow walk, few
    resets) or ``builtin`` (the built-in set of 5-9 s clips)."""
    from pgmt.motion.library import MotionLibrary
    from pgmt.motion.process import process_clip
    from pgmt.motion.testing import synthetic_raw_clip

    if kind == "builtin":
        return MotionLibrary.from_config(device=device)
    if kind != "synthetic":
        raise ValueError(f"motions={kind!r}; use 'synthetic' or 'builtin'")
    clips = [
        process_clip(synthetic_raw_clip(num_frames=6000, name=f"bench{i}", speed=s,
                                        yaw_rate=0.2, joint_amp=0.05))
        for i, s in enumerate((0.0, 0.3))
    ]  # fmt: skip
    return MotionLibrary(clips, device=device)


def build_env_and_raw(
    stage: str,
    worlds: int,
    backend: str,
    device: str,
    motions,
    *,
    randomization: bool = True,
    cuda_graphs: bool = True,
    nthread: int = 1,
    terrain=None,
    compile_: bool = False,
):
    """A ``TrackingEnv`` of ``stage`` and a second, raw sim of the same scene, both ``worlds``
    worlds; ``terrain`` (stage ``inject``): the terrain both stand on; ``compile_``:
    ``EnvConfig.compile``. Returns ``(env, raw)``."""
    from pgmt.envs import EnvConfig, RandomizationConfig, TrackingEnv
    from pgmt.sim import build_scene, make_sim

    opts = {"nthread": nthread} if backend == "mujoco" else {}
    rz = RandomizationConfig(enabled=randomization)
    cfg = EnvConfig(num_envs=worlds, stage=stage, backend=backend, device=device,
                    randomization=rz, cuda_graphs=cuda_graphs, compile=compile_)  # fmt: skip
    model = build_scene(terrain)
    env = TrackingEnv(cfg, motions, sim=make_sim(backend, model, worlds, device=device, **opts),
                      terrain=terrain)  # fmt: skip
    raw = make_sim(backend, model, worlds, device=device, **opts)
    return env, raw


class PhysicsTimer:
    """Stands in for ``sim.step`` and times it: process CPU time on the CPU; on CUDA, CUDA
    events around each call, read at the block's end, so the env step keeps running ahead of
    the device (a host sync around each physics step would add the host's own time to the env's,
    which training, free of syncs, overlaps with the device's work)."""

    def __init__(self, sim_step, cuda: bool) -> None:
        self._step, self._cuda = sim_step, cuda
        self._cpu_s = 0.0
        self._events: list[tuple[torch.cuda.Event, torch.cuda.Event]] = []

    def __call__(self, targets: torch.Tensor) -> None:
        if not self._cuda:
            c0 = time.process_time()
            self._step(targets)
            self._cpu_s += time.process_time() - c0
            return
        start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
        start.record()
        self._step(targets)
        end.record()
        self._events.append((start, end))

    def start_block(self) -> None:
        self._cpu_s, self._events = 0.0, []

    def block_s(self) -> float:
        """Physics seconds since `start_block` (CUDA: call after synchronising)."""
        if not self._cuda:
            return self._cpu_s
        return sum(start.elapsed_time(end) for start, end in self._events) / 1e3


def time_env_and_raw(
    env, raw, *, steps: int, repeats: int, warmup: int, gain_scale: float
) -> dict[str, object]:
    """Time ``env.step_and_maybe_reset`` (zero actions) against ``raw.step`` + every read-out.

    Both sides get the PD gains times ``gain_scale``; ``repeats`` interleaved blocks of
    ``steps`` control steps after ``warmup`` untimed ones, each side's fastest block counts.
    Times in seconds per block: ``env_s``/``raw_s`` (CUDA: synchronised wall time; CPU:
    process CPU time), ``env_wall_s``/``raw_wall_s`` (wall time), ``env_physics_s`` (the
    env's own ``sim.step`` time in its fastest block, `PhysicsTimer`: no host sync inside a
    block); ``episodes_finished`` in the timed blocks.
    """
    from pgmt.bench.sim import READOUTS

    n = raw.num_worlds
    ids = torch.arange(n, device=raw.device)
    for sim in (env.sim, raw):
        sim.set_actuator_gains(ids, gain_scale * sim.default_kp.repeat(n, 1),
                               gain_scale * sim.default_kd.repeat(n, 1))  # fmt: skip
    td = env.reset()
    raw.reset(ids, env.sim.qpos.clone(), env.sim.qvel.clone())
    # the env's own physics time, to separate its overhead from physics that got dearer (fallen
    # robots have more contacts than the raw side's standing ones)
    cuda = env.device.type == "cuda"
    clock = time.perf_counter if cuda else time.process_time  # GPU: synchronised wall time
    physics = PhysicsTimer(env.sim.step, cuda)

    action = torch.zeros(n, 29, device=env.device)
    targets = env._default_q.expand(n, -1).contiguous()

    def env_block(steps: int) -> tuple[float, float, float]:
        nonlocal td
        physics.start_block()
        _sync(env.device)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            td["action"] = action
            _, td = env.step_and_maybe_reset(td)
        _sync(env.device)
        return time.perf_counter() - t0, time.process_time() - c0, physics.block_s()

    def raw_block(steps: int) -> tuple[float, float]:
        _sync(raw.device)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            raw.step(targets)
            for name in READOUTS:
                getattr(raw, name)
        _sync(raw.device)
        return time.perf_counter() - t0, time.process_time() - c0

    def readout_block(steps: int) -> float:
        """The read-outs alone (each step's physics untimed), outside the timed raw blocks so
        their per-step syncs do not slow the raw side."""
        total = 0.0
        for _ in range(steps):
            raw.step(targets)
            _sync(raw.device)
            r0 = clock()
            for name in READOUTS:
                getattr(raw, name)
            _sync(raw.device)
            total += clock() - r0
        return total

    env.sim.step = physics
    try:
        env_block(warmup)
        raw_block(warmup)
        env.episode_stats()
        t_env, t_raw, t_readout = [], [], []
        for _ in range(repeats):
            t_env.append(env_block(steps))
            t_raw.append(raw_block(steps))
            t_readout.append(readout_block(steps))
        stats = env.episode_stats()
    finally:
        del env.sim.step  # back to the sim's own method
    we, wr = min(t[0] for t in t_env), min(t[0] for t in t_raw)  # wall
    te, tr = min(t[1] for t in t_env), min(t[1] for t in t_raw)  # CPU
    k = 0 if cuda else 1  # GPU: wall time (CPU time does not see the device's work)
    best = min(t_env, key=lambda t: t[k])
    if cuda:
        te, tr = we, wr
    return {
        "env_s": te,
        "raw_s": tr,
        "env_wall_s": we,
        "raw_wall_s": wr,
        "env_physics_s": best[2],  # the env's sim.step time in its fastest block
        "raw_readout_s": min(t_readout),  # read-outs of one block of steps, fastest
        "episodes_finished": stats.get("episode/count", 0.0),
        "timing": ("wall time" if cuda else "process CPU time") + ", fastest block of each side",
    }


def measure(args: argparse.Namespace) -> dict[str, object]:
    from pgmt.bench.sim import machine_name

    n = args.worlds
    if args.torch_threads > 0:
        torch.set_num_threads(args.torch_threads)
    terrain = None
    if args.stage == "inject":
        from pgmt.terrain import TerrainConfig, generate_terrain

        terrain = generate_terrain(TerrainConfig(), seed=0)
    motions = bench_motions(args.motions, args.device)
    env, raw = build_env_and_raw(args.stage, n, args.backend, args.device, motions,
                                 randomization=not args.no_randomization,
                                 cuda_graphs=args.cuda_graphs,
                                 nthread=args.nthread, terrain=terrain,
                                 compile_=args.compile)  # fmt: skip
    if args.sync_free:
        env.sync_free = True  # the CUDA code path (on CUDA it already is)
    t = time_env_and_raw(env, raw, steps=args.steps, repeats=args.repeats, warmup=args.warmup,
                         gain_scale=args.gain_scale)  # fmt: skip
    te, tr, we, wr = t["env_s"], t["raw_s"], t["env_wall_s"], t["raw_wall_s"]
    own_physics = t["env_physics_s"]
    profiled = {}
    if args.profile:
        profiled["profile"] = profile_env(env, args.profile, args.trace)
    if args.compile:
        profiled["compiled"] = compiled_summary()
    if args.count_ops:
        from pgmt.bench.opcount import count_env_ops

        profiled["op_count"] = count_env_ops(env, args.count_ops)
    return {
        "benchmark": "env",
        "backend": args.backend,
        "device": str(env.device),
        "stage": args.stage,
        "worlds": n,
        "steps": args.steps,
        "repeats": args.repeats,
        "gain_scale": args.gain_scale,
        "randomization": not args.no_randomization,
        "cuda_graphs": args.cuda_graphs and env.device.type == "cuda",
        "motions": args.motions,
        "compile": args.compile,
        "sync_free": env.sync_free,
        "env_steps_per_s": n * args.steps / te,
        "sim_env_steps_per_s": n * args.steps / tr,
        "ratio": te / tr,
        "wall_ratio": we / wr,
        "overhead_ratio": te / own_physics,
        "wrapped_ratio": te / (own_physics + t["raw_readout_s"]),
        "env_physics_ms_per_step": 1e3 * own_physics / args.steps,
        "readout_ms_per_step": 1e3 * t["raw_readout_s"] / args.steps,
        "env_ms_per_step": 1e3 * te / args.steps,
        "sim_ms_per_step": 1e3 * tr / args.steps,
        "nthread": args.nthread,
        "episodes_finished": t["episodes_finished"],
        "resets_per_step": t["episodes_finished"] / (args.repeats * args.steps),
        "machine": machine_name(args.device),
        "torch_threads": torch.get_num_threads(),
        "timing": t["timing"],
        **profiled,
    }


def compiled_summary() -> dict[str, int]:
    """What ``torch.compile`` made of the process's compiled code so far: graphs, graph
    breaks, and the kernels inductor generated for them (triton on a card, C++ on the CPU)."""
    import torch._inductor.metrics
    from torch._dynamo.utils import counters

    return {"graphs": counters["stats"]["unique_graphs"],
            "graph_breaks": sum(counters["graph_break"].values()),
            "kernels": torch._inductor.metrics.generated_kernel_count}  # fmt: skip


def zero_action_stepper(env):
    """Resets every env; returns ``step()``, one ``step_and_maybe_reset`` with zero actions."""
    carry = {"td": env.reset()}
    action = torch.zeros(env.batch_size[0], 29, device=env.device)

    def step() -> None:
        carry["td"]["action"] = action
        _, carry["td"] = env.step_and_maybe_reset(carry["td"])

    return step


def profile_env(env, steps: int, trace: str | None = None) -> dict[str, object]:
    """`pgmt.bench.profile.profile_steps` over ``steps`` env steps (`zero_action_stepper`)."""
    from pgmt.bench.profile import profile_steps

    return profile_steps(zero_action_stepper(env), steps, env.device, trace=trace)


def run(args: argparse.Namespace) -> int:
    if args.worlds < 1 or args.steps < 1 or args.repeats < 1 or args.warmup < 0:
        raise SystemExit("--worlds, --steps, --repeats must be >= 1 and --warmup >= 0")
    if args.profile < 0:
        raise SystemExit(f"--profile={args.profile} must be >= 0 (0: no profile)")
    if args.trace and not args.profile:
        raise SystemExit("--trace needs --profile STEPS")
    if args.count_ops < 0:
        raise SystemExit(f"--count-ops={args.count_ops} must be >= 0 (0: no count)")
    if args.count_ops and args.device == "cuda" and args.cuda_graphs:
        raise SystemExit("--count-ops counts dispatched ops, and CUDA graph replays dispatch "
                         "none: add --no-cuda-graphs")  # fmt: skip
    result = measure(args)
    if args.json:
        print(json.dumps(result))
    else:
        from pgmt.bench.opcount import format_op_count
        from pgmt.bench.profile import format_profile

        profiled = result.pop("profile", None)
        op_count = result.pop("op_count", None)
        width = max(len(k) for k in result)
        for k, v in result.items():
            text = f"{v:,.3f}" if isinstance(v, float) else str(v)
            print(f"{k:<{width}}  {text}")
        if profiled is not None:
            print("\nprofile of the env step\n" + format_profile(profiled), end="")
        if op_count is not None:
            print("\ntorch ops of the env step\n" + format_op_count(op_count), end="")
    return 0


if __name__ == "__main__":
    import sys

    p = argparse.ArgumentParser(prog="python -m pgmt.bench.env", description=__doc__)
    add_arguments(p)
    sys.exit(run(p.parse_args()))
