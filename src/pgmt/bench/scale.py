"""``python -m pgmt.bench scale``: physics, env and PPO throughput over scenes and world counts.

One markdown table (card, date and command line in its header) with a row per scene in
``--scenes`` and N in ``--worlds``, then the issue's targets marked met or missed::

    python -m pgmt.bench scale                       # GPU: flat,terrain x 1024..16384 + 15360
    python -m pgmt.bench scale --scenes terrain --worlds 8192 --ppo-worlds 15360 --out t.md
    python -m pgmt.bench scale --device cpu --backend mujoco --worlds 4 --steps 3 --ppo-iters 1

Columns of a row (scene ``flat`` = ``build_scene(None)`` with the stage-1 ``pretrain`` env,
``terrain`` = ``generate_terrain(TerrainConfig(), seed=0)`` with the stage-2 ``inject`` env):

- raw: env-steps/s of ``BatchedSim.step`` + every read-out; env: of
  ``TrackingEnv.step_and_maybe_reset`` (observations, rewards, auto-resets, zero actions, no
  learning); env/raw: env time / raw time per step; env/own physics: env time / (the env's
  own ``sim.step`` time + the raw side's read-out time), the env against the physics of its
  own worlds (``bench env``'s ``wrapped_ratio``: with zero actions its robots fall and reset,
  which makes their physics dearer than the raw side's standing ones). Both sides as
  ``bench env`` times them
  (`pgmt.bench.env.time_env_and_raw`): the same scene and N, PD gains x ``--gain-scale`` (8:
  the G1 stands), randomisation on, ``--repeats`` interleaved blocks of ``--steps`` control
  steps, each side's fastest block.
- PPO: the training configuration (``RunConfig`` defaults through ``resolve_hardware`` and
  ``with_num_envs``; env and policy built by ``pgmt.build.build_env`` / ``build_policy_for``;
  stage-1 policy on flat, stage-2 on terrain, fresh weights), one warm-up ``Trainer.iterate()``
  then the mean of ``--ppo-iters`` timed ones of ``--steps-per-env`` steps per env; of which
  collect (the rollout: env steps and acting) and GAE + update, the trainer's
  ``perf/<phase>_s`` (on CUDA the device's clock, `pgmt.rl.phases.PhaseClock`).
- memory (CUDA, the PPO part of the row): torch peak = ``torch.cuda.max_memory_allocated``
  since ``reset_peak_memory_stats`` at the start of the PPO part (torch tensors only: env and
  trainer built, the warm-up iteration, the timed ones); of which timed iterations = the same
  over the timed iterations alone (steady training, without the build's and the first
  iteration's one-off peaks: compilation, graph capture); torch
  reserved = ``torch.cuda.max_memory_reserved`` over the same span (what torch's caching
  allocator held: tensors plus cached, possibly fragmented blocks); warp =
  bytes in use in warp's CUDA mempool after the timed iterations (mujoco-warp allocates its
  Model/Data through warp, which torch does not see; warp can take a custom allocator, but
  that is not done here); device used = total - free of ``torch.cuda.mem_get_info`` after the
  timed iterations (the whole card: CUDA context, torch's cache, warp's pool, other processes);
  device before = the same at the start of the PPO part, once the part before it has been
  freed (what the process holds with nothing of the part built: CUDA context, loaded kernels,
  the driver's local-memory reserve, and anything an earlier part failed to free).

``--ppo-worlds`` rows (default on CUDA: terrain at 15,360) time only PPO and memory. A part
that runs out of memory shows ``OOM`` and the benchmark goes on with the next one; cells not
measured show ``not run``. GPU: CUDA-synchronised wall time; CPU: process CPU time for raw/env,
wall time for PPO.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import gc
import json
import math
import os
import shlex
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from pgmt.bench.env import _sync, bench_motions, build_env_and_raw, time_env_and_raw
from pgmt.bench.sim import _version, machine_name

SCENES: dict[str, str] = {"flat": "pretrain", "terrain": "inject"}
"""Scene name -> the training stage whose env and policy run on it."""
NOT_RUN = "not run"
OOM = "OOM"
ERROR = "error"
GIB = 2**30
PHYSICS_KEYS = ("raw_env_steps_per_s", "env_env_steps_per_s", "env_raw_ratio",
                "env_wrapped_ratio")  # fmt: skip
PPO_KEYS = ("ppo_env_steps_per_s", "ppo_s_per_iteration", "ppo_collect_s", "ppo_learn_s",
            "ppo_initial_ratio_error")  # fmt: skip
PPO_PHASES = ("collect", "advantage", "update")
"""The trainer's ``perf/<phase>_s`` (`pgmt.rl.phases.PhaseClock`: the device's clock on CUDA)."""
MEMORY_KEYS = ("torch_peak_gib", "torch_timed_peak_gib", "torch_reserved_gib", "warp_pool_gib",
               "device_before_gib", "device_used_gib")  # fmt: skip
COLUMNS: tuple[tuple[str, str, str], ...] = (  # (row key, heading, format)
    ("scene", "scene", "s"),
    ("worlds", "N", "d"),
    ("raw_env_steps_per_s", "raw physics env-steps/s", ",.0f"),
    ("env_env_steps_per_s", "TrackingEnv env-steps/s", ",.0f"),
    ("env_raw_ratio", "env/raw time", ".3f"),
    ("env_wrapped_ratio", "env/own physics time", ".3f"),
    ("ppo_env_steps_per_s", "PPO env-steps/s", ",.0f"),
    ("ppo_s_per_iteration", "PPO s/iter", ".3f"),
    ("ppo_collect_s", "of which collect s", ".3f"),
    ("ppo_learn_s", "GAE + update s", ".3f"),
    ("ppo_initial_ratio_error", "PPO ratio error", ".1e"),
    ("torch_peak_gib", "torch peak GiB", ".2f"),
    ("torch_timed_peak_gib", "of which timed iterations GiB", ".2f"),
    ("torch_reserved_gib", "torch reserved GiB", ".2f"),
    ("warp_pool_gib", "warp pool GiB", ".2f"),
    ("device_before_gib", "device before GiB", ".2f"),
    ("device_used_gib", "device used GiB", ".2f"),
)


def _int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give comma-separated integers") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: give comma-separated integers >= 1")
    return values


def _scene_list(text: str) -> list[str]:
    scenes = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in scenes if s not in SCENES]
    if not scenes or bad:
        raise argparse.ArgumentTypeError(f"{text!r}: use a comma list of {tuple(SCENES)}")
    return scenes


def parse_ppo_worlds(text: str) -> list[tuple[str, int]]:
    """``"15360,flat:8000"`` -> ``[("terrain", 15360), ("flat", 8000)]`` (a bare N is terrain,
    the stage-2 target); ``""`` or ``"none"`` -> no rows."""
    if text.strip().lower() in ("", "none"):
        return []
    out = []
    for item in text.split(","):
        scene, _, n = item.strip().rpartition(":")
        scene = scene or "terrain"
        if scene not in SCENES or not n.isdigit() or int(n) < 1:
            raise argparse.ArgumentTypeError(
                f"--ppo-worlds item {item!r}: use N (terrain) or SCENE:N with SCENE in "
                f"{tuple(SCENES)} and N >= 1"
            )
        out.append((scene, int(n)))
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"),
                        help="auto: cuda when torch sees a GPU")  # fmt: skip
    parser.add_argument("--backend", default="auto", choices=("auto", "mujoco", "mjwarp"),
                        help="auto: mjwarp on cuda, mujoco on the CPU")  # fmt: skip
    parser.add_argument("--scenes", type=_scene_list, default=["flat", "terrain"],
                        help="comma list of flat (stage 1) and terrain (stage 2)")  # fmt: skip
    parser.add_argument("--worlds", type=_int_list, default=[1024, 4096, 8192, 16384],
                        help="comma list of world counts N")  # fmt: skip
    parser.add_argument("--ppo-worlds", default=None,
                        help="extra PPO-only rows: comma list of N (terrain) or SCENE:N; "
                        "default: 15360 on cuda when terrain is in --scenes, else none")  # fmt: skip
    parser.add_argument("--steps", type=int, default=50, help="raw/env: steps per timed block")
    parser.add_argument("--repeats", type=int, default=3, help="raw/env: interleaved blocks")
    parser.add_argument("--warmup", type=int, default=10, help="raw/env: untimed steps first")
    parser.add_argument("--gain-scale", type=float, default=8.0,
                        help="raw/env: PD gain factor (8: the G1 stands at zero action)")  # fmt: skip
    parser.add_argument("--motions", choices=("synthetic", "builtin"), default="synthetic",
                        help="raw/env motions, as in bench env (PPO: the RunConfig's)")  # fmt: skip
    parser.add_argument("--nthread", type=int, default=1,
                        help="raw/env, mujoco backend: physics threads (0: all cores)")  # fmt: skip
    parser.add_argument("--ppo-iters", type=int, default=3, help="timed PPO iterations")
    parser.add_argument("--steps-per-env", type=int, default=24,
                        help="PPO: control steps per env per iteration")  # fmt: skip
    parser.add_argument("--recovery", choices=("pool", "off"), default="pool",
                        help="PPO stage 1: recovery pool built once in a temporary directory, "
                        "or the recovery curriculum off")  # fmt: skip
    parser.add_argument("--skip-ppo", action="store_true", help="raw/env columns only")
    parser.add_argument("--cuda-graphs", action=argparse.BooleanOptionalAction, default=True,
                        help="env step in CUDA graphs (EnvConfig.cuda_graphs), env and PPO columns; CUDA only")  # fmt: skip
    parser.add_argument("--matmul-precision", choices=("highest", "high"), default="highest",
                        help="float32 matmuls in PPO: highest (float32) or high (TF32)")  # fmt: skip
    parser.add_argument("--compile", action="store_true",
                        help="env.compile: torch.compile the env step's tensor work (env and PPO columns)")  # fmt: skip
    parser.add_argument("--compile-model", action="store_true",
                        help="PPO: trainer.compile_model (torch.compile the policy's parts)")  # fmt: skip
    parser.add_argument("--release-cache", action="store_true",
                        help="PPO: trainer.release_cache (torch's cache emptied after collection)")  # fmt: skip
    parser.add_argument("--micro-batches", type=int, default=1,
                        help="PPO: ppo.micro_batches (chunks per minibatch; less memory)")  # fmt: skip
    parser.add_argument("--profile-ppo", action="store_true",
                        help="PPO: also profile one more iteration (pgmt.bench.profile: "
                        "kernel time against wall time, the top kernels)")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="also print the rows as JSON lines")
    parser.add_argument("--out", type=Path, default=None, help="append the markdown to FILE")


# ---------------------------------------------------------------------------- memory
def is_oom(exc: BaseException) -> bool:
    """Whether ``exc`` is a GPU allocation failure (torch's, or warp's ``Failed to allocate``)."""
    if isinstance(exc, torch.cuda.OutOfMemoryError):
        return True
    text = str(exc).lower()
    return isinstance(exc, RuntimeError) and (
        "failed to allocate" in text or "out of memory" in text
    )


def _warp_device(device: torch.device):
    """The warp device of ``device`` when warp is loaded and its mempool is on, else None."""
    if device.type != "cuda" or "warp" not in sys.modules:
        return None
    import warp as wp

    try:
        index = device.index if device.index is not None else torch.cuda.current_device()
        d = wp.get_device(f"cuda:{index}")
        return d if wp.is_mempool_enabled(d) else None
    except Exception:  # noqa: BLE001 (an odd warp build: no pool figures, nothing else lost)
        return None


def warp_pool_used_gib(device: torch.device) -> float | None:
    """GiB in use in warp's CUDA mempool on ``device`` (None: no warp pool there)."""
    d = _warp_device(device)
    if d is None:
        return None
    import warp as wp

    return wp.get_mempool_used_mem_current(d) / GIB


def release_memory(device: torch.device) -> None:
    """Free what dropped objects held: Python cycles, torch's cache, warp's pool reserve."""
    gc.collect()
    if device.type != "cuda":
        return
    torch.cuda.synchronize(device)
    torch.cuda.empty_cache()
    d = _warp_device(device)
    if d is not None:  # a zero release threshold returns the pool's free blocks on the sync
        import warp as wp

        keep = wp.get_mempool_release_threshold(d)
        wp.set_mempool_release_threshold(d, 0)
        wp.synchronize_device(d)
        wp.set_mempool_release_threshold(d, keep)


def _torch_peaks_gib(device: torch.device) -> tuple[float, float]:
    """``(allocated, reserved)`` peaks (GiB) since torch's last peak reset (0 off CUDA)."""
    if device.type != "cuda":
        return 0.0, 0.0
    return (torch.cuda.max_memory_allocated(device) / GIB,
            torch.cuda.max_memory_reserved(device) / GIB)  # fmt: skip


def device_used_gib(device: torch.device) -> float:
    free, total = torch.cuda.mem_get_info(device)
    return (total - free) / GIB


# ---------------------------------------------------------------------------- context
@dataclasses.dataclass
class Context:
    """What every cell shares: the resolved device/backend, the run config, terrain, motions."""

    args: argparse.Namespace
    device: torch.device
    backend: str
    run_cfg: Any  # pgmt.runconfig.RunConfig after resolve_hardware
    tmp_dir: Path
    alloc_conf: str | None = None  # CUDA allocator settings in effect (None: torch's defaults)
    terrain: Any = None
    _bench_motions: Any = None
    _ppo_motions: Any = None

    def terrain_of(self, scene: str):
        if scene != "terrain":
            return None
        if self.terrain is None:
            from pgmt.terrain import TerrainConfig, generate_terrain

            self.terrain = generate_terrain(TerrainConfig(), seed=0)
        return self.terrain

    @property
    def bench_motions(self):
        if self._bench_motions is None:
            self._bench_motions = bench_motions(self.args.motions, str(self.device))
        return self._bench_motions

    @property
    def ppo_motions(self):
        if self._ppo_motions is None:
            from pgmt.build import load_motions

            self._ppo_motions = load_motions(self.run_cfg)
        return self._ppo_motions


def resolve_device(device: str, backend: str) -> tuple[str, str]:
    """``(device, backend)`` with ``auto`` filled in; a clear error for impossible pairs."""
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise SystemExit("--device cuda but torch sees no CUDA device; use --device cpu")
    if backend == "auto":
        backend = "mjwarp" if device == "cuda" else "mujoco"
    if backend == "mujoco" and device != "cpu":
        raise SystemExit("--backend mujoco runs on the CPU only; use --backend mjwarp on cuda")
    return device, backend


def make_context(args: argparse.Namespace, tmp_dir: Path) -> Context:
    """Resolve the device and build the PPO ``RunConfig`` (training defaults, no wandb/bar)."""
    from pgmt.envs.config import EnvConfig, RecoveryConfig
    from pgmt.hardware import apply_cuda_alloc_conf, resolve_hardware
    from pgmt.rl.config import PPOConfig, TrainerConfig
    from pgmt.runconfig import RunConfig

    device, backend = resolve_device(args.device, args.backend)
    alloc_conf = None
    if device != "cpu":  # as pgmt.run does, before CUDA starts
        alloc_conf = apply_cuda_alloc_conf(RunConfig.cuda_alloc_conf, os.environ)
    trainer = TrainerConfig(loggers=["jsonl"], progress_bar=False, steps_per_env=args.steps_per_env,
                            compile_model=args.compile_model,
                            release_cache=args.release_cache)  # fmt: skip
    ppo = PPOConfig(micro_batches=args.micro_batches)
    env = EnvConfig(recovery=RecoveryConfig(enabled=args.recovery == "pool"),
                    cuda_graphs=args.cuda_graphs, compile=args.compile)  # fmt: skip
    cfg = RunConfig(device=device, backend=backend, num_envs=max(args.worlds),
                    matmul_precision=args.matmul_precision, cache_dir=str(tmp_dir / "cache"),
                    trainer=trainer, ppo=ppo, env=env)  # fmt: skip
    cfg = resolve_hardware(cfg)
    return Context(args=args, device=torch.device(cfg.device), backend=cfg.backend,
                   run_cfg=cfg, tmp_dir=tmp_dir, alloc_conf=alloc_conf)  # fmt: skip


# ---------------------------------------------------------------------------- cells
def measure_physics(ctx: Context, scene: str, n: int) -> dict[str, Any]:
    """Raw sim vs ``TrackingEnv`` of ``scene`` at ``n`` worlds (gain scale, no learning)."""
    a = ctx.args
    t0 = time.perf_counter()
    env, raw = build_env_and_raw(SCENES[scene], n, ctx.backend, str(ctx.device),
                                 ctx.bench_motions, randomization=True, nthread=a.nthread,
                                 terrain=ctx.terrain_of(scene),
                                 cuda_graphs=a.cuda_graphs, compile_=a.compile)  # fmt: skip
    build_s = time.perf_counter() - t0
    t = time_env_and_raw(env, raw, steps=a.steps, repeats=a.repeats, warmup=a.warmup,
                         gain_scale=a.gain_scale)  # fmt: skip
    return {
        "raw_env_steps_per_s": n * a.steps / t["raw_s"],
        "env_env_steps_per_s": n * a.steps / t["env_s"],
        "env_raw_ratio": t["env_s"] / t["raw_s"],
        "env_wrapped_ratio": t["env_s"] / (t["env_physics_s"] + t["raw_readout_s"]),
        "env_overhead_ratio": t["env_s"] / t["env_physics_s"],
        "resets_per_step": t["episodes_finished"] / (a.repeats * a.steps),
        "physics_build_s": build_s,
    }


def build_ppo_env(ctx: Context, cfg: Any, scene: str):
    """The training env of ``scene``'s stage, as ``pgmt.run`` builds it (seeded)."""
    from pgmt.build import build_env

    torch.manual_seed(cfg.seed)
    return build_env(cfg, SCENES[scene], ctx.ppo_motions, cfg.seed)


def build_ppo_trainer(ctx: Context, cfg: Any, scene: str, env, run_dir: Path):
    """The policy of ``scene``'s stage on ``env`` and its ``Trainer``, as ``pgmt.run`` builds
    them (``cfg``: ``ctx.run_cfg`` at the env's count)."""
    from pgmt.build import build_policy_for
    from pgmt.rl.trainer import Trainer

    stage = SCENES[scene]
    policy = build_policy_for(cfg, env, stage)
    trainer_cfg = dataclasses.replace(cfg.trainer, stage=stage, seed=cfg.seed,
                                      max_iterations=cfg.stage_iterations(stage))  # fmt: skip
    return Trainer(env, policy.actor, policy.critic, cfg.ppo, trainer_cfg, run_dir, model=policy,
                   critic_head=policy.critic_head_module)  # fmt: skip


def measure_ppo(ctx: Context, scene: str, n: int) -> dict[str, Any]:
    """Real ``Trainer.iterate()`` calls of the stage of ``scene`` at ``n`` envs, with memory."""
    from pgmt.hardware import with_num_envs

    a, dev = ctx.args, ctx.device
    cfg = with_num_envs(ctx.run_cfg, n)
    before = None
    if dev.type == "cuda":
        before = device_used_gib(dev)
        torch.cuda.reset_peak_memory_stats(dev)
    t0 = time.perf_counter()
    env = build_ppo_env(ctx, cfg, scene)
    trainer = build_ppo_trainer(ctx, cfg, scene, env, ctx.tmp_dir / f"run-{scene}-{n}")
    try:
        trainer.iterate()  # warm-up: collector, first reset, CUDA graphs, allocator
        build_s = time.perf_counter() - t0
        build_peaks = _torch_peaks_gib(dev)
        if dev.type == "cuda":
            torch.cuda.reset_peak_memory_stats(dev)  # the timed iterations' own peaks from here
        wall, reported, ratio_error = [], [], []
        phases: dict[str, list[float]] = {name: [] for name in PPO_PHASES}
        for _ in range(a.ppo_iters):
            _sync(dev)
            t1 = time.perf_counter()
            metrics = trainer.iterate()
            _sync(dev)
            wall.append(time.perf_counter() - t1)
            reported.append(float(metrics["perf/s_per_iteration"]))
            ratio_error.append(float(metrics["ppo/initial_ratio_error"]))
            for name, values in phases.items():
                values.append(float(metrics[f"perf/{name}_s"]))
        out: dict[str, Any] = {
            "ppo_s_per_iteration": sum(wall) / len(wall),
            "ppo_trainer_s_per_iteration": sum(reported) / len(reported),
            "ppo_initial_ratio_error": max(ratio_error),
            "ppo_build_s": build_s,
            **{f"ppo_{name}_s": sum(v) / len(v) for name, v in phases.items()},
        }
        out["ppo_learn_s"] = out["ppo_advantage_s"] + out["ppo_update_s"]
        out["ppo_env_steps_per_s"] = n * a.steps_per_env / out["ppo_s_per_iteration"]
        if dev.type == "cuda":
            timed_peaks = _torch_peaks_gib(dev)
            out["torch_peak_gib"] = max(build_peaks[0], timed_peaks[0])
            out["torch_timed_peak_gib"] = timed_peaks[0]
            out["torch_reserved_gib"] = max(build_peaks[1], timed_peaks[1])
            warp = warp_pool_used_gib(dev)
            out["warp_pool_gib"] = "n/a" if warp is None else warp
            out["device_before_gib"] = before
            out["device_used_gib"] = device_used_gib(dev)
        if a.profile_ppo:  # after the timing and memory figures, which it would disturb
            from pgmt.bench.profile import profile_steps

            out["ppo_profile"] = profile_steps(trainer.iterate, 1, dev)
        return out
    finally:
        trainer.close()


def _attempt(
    fn: Callable[[Context, str, int], dict[str, Any]], ctx: Context, scene: str, n: int
) -> tuple[dict[str, Any] | None, str | None]:
    """``fn(ctx, scene, n)``, or ``(None, "OOM" | "error")`` after freeing what it held."""
    marker = None
    result = None
    try:
        result = fn(ctx, scene, n)
    except Exception as exc:  # noqa: BLE001 (one failed cell must not lose the table)
        marker = OOM if is_oom(exc) else ERROR
        print(f"[scale] {scene} N={n} {fn.__name__}: {marker}: {type(exc).__name__}: "
              f"{str(exc).splitlines()[0] if str(exc) else ''}", file=sys.stderr)  # fmt: skip
        if marker == ERROR:
            traceback.print_exc(file=sys.stderr)
    release_memory(ctx.device)
    return result, marker


def measure_row(ctx: Context, scene: str, n: int, physics: bool) -> dict[str, Any]:
    """One row: the raw/env part (when ``physics``) and the PPO part, each on its own."""
    row: dict[str, Any] = {"scene": scene, "worlds": n, "stage": SCENES[scene],
                           "part": "all" if physics else "ppo"}  # fmt: skip
    row.update(dict.fromkeys(PHYSICS_KEYS + PPO_KEYS + MEMORY_KEYS, NOT_RUN))
    if physics:
        result, marker = _attempt(measure_physics, ctx, scene, n)
        row.update(result or dict.fromkeys(PHYSICS_KEYS, marker))
    if not ctx.args.skip_ppo:
        result, marker = _attempt(measure_ppo, ctx, scene, n)
        row.update(result or dict.fromkeys(PPO_KEYS + MEMORY_KEYS, marker))
    return row


def plan(args: argparse.Namespace, device: str | torch.device) -> list[tuple[str, int, bool]]:
    """``(scene, N, raw/env too?)`` of every row, by scene then N (``device``: e.g. ``cuda:0``)."""
    text = args.ppo_worlds
    if text is None:
        on_cuda = torch.device(device).type == "cuda"
        text = "15360" if on_cuda and "terrain" in args.scenes else ""
    extra = parse_ppo_worlds(text)
    cells = []
    for scene in args.scenes:
        ns = {n: True for n in args.worlds}
        for s, n in extra:
            if s == scene:
                ns.setdefault(n, False)
        cells += [(scene, n, ns[n]) for n in sorted(ns)]
    return cells


def measure_rows(args: argparse.Namespace) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Measure every row; returns ``(rows, info)`` (info: what the header tells)."""
    _check(args)
    torch.set_flush_denormal(True)  # as pgmt.run does (subnormal floats slow CPU kernels)
    with tempfile.TemporaryDirectory(prefix="pgmt-bench-scale-") as tmp:
        ctx = make_context(args, Path(tmp))
        info = header_info(args, ctx)
        rows = []
        for scene, n, physics in plan(args, ctx.device):
            row = measure_row(ctx, scene, n, physics)
            rows.append(row)
            print("[scale] " + " ".join(f"{k}={_fmt(row[k], f)}" for k, _, f in COLUMNS),
                  file=sys.stderr, flush=True)  # fmt: skip
    return rows, info


def _check(args: argparse.Namespace) -> None:
    for name in ("steps", "repeats", "ppo_iters", "steps_per_env"):
        if getattr(args, name) < 1:
            raise SystemExit(f"--{name.replace('_', '-')}={getattr(args, name)}: use >= 1")
    if args.warmup < 0:
        raise SystemExit(f"--warmup={args.warmup}: use >= 0")
    if args.ppo_worlds is not None:
        try:
            parse_ppo_worlds(args.ppo_worlds)
        except argparse.ArgumentTypeError as exc:
            raise SystemExit(str(exc)) from None


# ---------------------------------------------------------------------------- report
def header_info(args: argparse.Namespace, ctx: Context) -> dict[str, Any]:
    argv = getattr(args, "argv", None)
    if argv is not None:
        command = "python -m pgmt.bench " + shlex.join(argv)
    else:  # called as a function: every option spelled out
        command = "python -m pgmt.bench scale " + shlex.join(_reconstructed(args))
    cuda = ctx.device.type == "cuda"
    return {
        "machine": machine_name(ctx.device.type),
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "command": command,
        "device": str(ctx.device),
        "backend": ctx.backend,
        "timing": (
            "CUDA-synchronised wall time (torch.cuda.synchronize around every timed block)"
            if cuda
            else "raw/env: process CPU time; PPO: wall time (perf_counter)"
        ),
        "recovery": (
            "recovery pool built once in a temporary directory"
            if args.recovery == "pool"
            else "recovery curriculum off"
        ),
        "cuda_graphs": bool(args.cuda_graphs and cuda),
        "alloc_conf": (ctx.alloc_conf or "torch's defaults") if cuda else None,
        "versions": {"torch": torch.__version__, "mujoco": _version("mujoco"),
                     "mujoco_warp": _version("mujoco_warp"), "warp": _version("warp-lang")},
    }  # fmt: skip


def _reconstructed(args: argparse.Namespace) -> list[str]:
    out = []
    for action_key in ("device", "backend", "scenes", "worlds", "ppo_worlds", "steps", "repeats",
                       "warmup", "gain_scale", "motions", "nthread", "ppo_iters",
                       "steps_per_env", "recovery", "matmul_precision",
                       "micro_batches"):  # fmt: skip
        value = getattr(args, action_key)
        if value is None:
            continue
        if isinstance(value, list):
            value = ",".join(str(v) for v in value)
        out += [f"--{action_key.replace('_', '-')}", str(value)]
    return (
        out + (["--skip-ppo"] if args.skip_ppo else [])
        + ([] if args.cuda_graphs else ["--no-cuda-graphs"])
        + (["--compile"] if args.compile else [])
        + (["--compile-model"] if args.compile_model else [])
        + (["--release-cache"] if args.release_cache else [])
    )  # fmt: skip


def _fmt(value: Any, spec: str) -> str:
    if isinstance(value, str) and spec not in ("s",):
        return value
    return format(value, spec)


def format_table(
    rows: list[dict[str, Any]], columns: tuple[tuple[str, str, str], ...] = COLUMNS
) -> str:
    """Markdown table of ``rows``, one column per ``(row key, heading, format)``; marker
    strings (``not run``, ``OOM``, ``n/a``) as they are."""
    lines = ["| " + " | ".join(h for _, h, _ in columns) + " |",
             "|" + "|".join("---" for _ in columns) + "|"]  # fmt: skip
    for row in rows:
        lines.append("| " + " | ".join(_fmt(row[k], f) for k, _, f in columns) + " |")
    return "\n".join(lines)


def _find(rows: list[dict[str, Any]], scene: str, n: int, key: str) -> Any:
    values = [r[key] for r in rows if r["scene"] == scene and r["worlds"] == n]
    numeric = [v for v in values if isinstance(v, float | int) and math.isfinite(v)]
    return numeric[0] if numeric else (values[0] if values else NOT_RUN)


def verdict(value: Any, limit: float, upper: bool, unit: str, spec: str) -> str:
    """``"1.08x: met (limit 1.15x)"`` / ``"1.22x: missed by 0.07x (limit 1.15x)"``; a marker
    (``not run``, ``OOM``) as it is."""
    if isinstance(value, str):
        return value
    fmt = lambda v: f"{format(v, spec)}{unit}"  # noqa: E731
    ok = value <= limit if upper else value >= limit
    if ok:
        return f"{fmt(value)}: met (limit {fmt(limit)})"
    return f"{fmt(value)}: missed by {fmt(abs(value - limit))} (limit {fmt(limit)})"


def targets_block(rows: list[dict[str, Any]]) -> str:
    """The issue's four targets beside the measured figures (``not run`` where unmeasured)."""
    lines = ["Targets (from the issue):"]
    for scene in dict.fromkeys(r["scene"] for r in rows) or ("flat",):
        value = _find(rows, scene, 8192, "env_wrapped_ratio")
        text = verdict(value, 1.15, True, "x", ".3f")
        if not isinstance(raw := _find(rows, scene, 8192, "env_raw_ratio"), str):
            text += f" [against the raw side's standing robots: {raw:.3f}x]"
        lines.append(f"- env <= 1.15x the raw physics it wraps at 8192 worlds ({scene}): {text}")
    value = _find(rows, "flat", 8192, "env_env_steps_per_s")
    lines.append("- >= 250,000 env-steps/s flat at 8192 without learning: "
                 f"{verdict(value, 250_000, False, '', ',.0f')}")  # fmt: skip
    value = _find(rows, "terrain", 15360, "ppo_s_per_iteration")
    lines.append(
        f"- stage-2 <= 3.0 s/iteration at 15,360 envs: {verdict(value, 3.0, True, ' s', '.3f')}"
    )
    value = _find(rows, "terrain", 15360, "device_used_gib")
    text = verdict(value, 15.0, True, " GiB", ".2f")
    if not isinstance(value, str):
        labels = {"torch_peak_gib": "torch", "torch_timed_peak_gib": "torch in the timed iterations",
                  "torch_reserved_gib": "torch reserved",
                  "warp_pool_gib": "warp", "device_before_gib": "before the part"}  # fmt: skip
        parts = [f"{label} {format(v, '.2f')} GiB" for k, label in labels.items()
                 if not isinstance(v := _find(rows, "terrain", 15360, k), str)]  # fmt: skip
        text += f" [device used; {', '.join(parts)}]" if parts else " [device used]"
    lines.append(f"- peak GPU memory <= 15 GiB at 15,360 envs (stage 2): {text}")
    return "\n".join(lines)


def format_report(
    rows: list[dict[str, Any]], info: dict[str, Any], args: argparse.Namespace
) -> str:
    v = info["versions"]
    header = [
        f"### `python -m pgmt.bench scale` — {info['machine']}, {info['date']}",
        "",
        f"Command: `{info['command']}`",
        "",
        f"- Device {info['device']}, backend {info['backend']}; torch {v['torch']}, mujoco "
        f"{v['mujoco']}, mujoco-warp {v['mujoco_warp']}, warp {v['warp']}.",
        f"- Timing: {info['timing']}. Env step in CUDA graphs: "
        f"{'yes' if info['cuda_graphs'] else 'no'}. Env step compiled (env.compile): "
        f"{'yes' if args.compile else 'no'}."
        + (
            f" CUDA allocator settings (PYTORCH_CUDA_ALLOC_CONF): {info['alloc_conf']}."
            if info.get("alloc_conf")
            else ""
        ),  # fmt: skip
        f"- raw/env: flat = `build_scene(None)` + stage `pretrain` env, terrain = "
        f"`generate_terrain(TerrainConfig(), seed=0)` + stage `inject` env; gain scale "
        f"{args.gain_scale:g}, randomisation on, {args.motions} motions, zero actions; fastest of "
        f"{args.repeats} interleaved blocks of {args.steps} control steps after {args.warmup} "
        "warm-up steps; env/raw = env time / raw time per step; env/own physics = env time / "
        "(the env's own physics time + the raw side's read-out time).",
        "- PPO: RunConfig defaults (randomisation on, built-in motions, default gains) via "
        "resolve_hardware/with_num_envs, env and policy as pgmt.run builds them (stage-1 policy "
        f"on flat, stage-2 on terrain); 1 warm-up + mean of {args.ppo_iters} timed "
        f"Trainer.iterate() of {args.steps_per_env} steps per env; wandb and progress bar off; "
        f"{info['recovery']}; float32 matmul precision {args.matmul_precision}; "
        f"{args.micro_batches} micro-batch(es) per minibatch; policy parts compiled "
        f"(trainer.compile_model): {'yes' if args.compile_model else 'no'}; torch's cache "
        f"emptied after collection (trainer.release_cache): "
        f"{'yes' if args.release_cache else 'no'}. PPO ratio "
        "error = the largest ppo/initial_ratio_error of the timed iterations (|mean importance "
        "ratio - 1| on the first minibatch, before any step: 0 when collector and update agree). "
        "Collect / GAE + update: the iteration's phases (trainer perf/<phase>_s; CUDA: timed by "
        "CUDA events on the device's clock).",
        "- Memory (CUDA; the PPO part of the row): torch peak = torch.cuda.max_memory_allocated "
        "since the part began (torch tensors only), of which timed iterations = the same over "
        "the timed iterations alone (no build, compile or first-iteration peaks); torch "
        "reserved = "
        "torch.cuda.max_memory_reserved over the same span (tensors + the allocator's cache); "
        "warp pool = bytes in use in warp's CUDA "
        "mempool after the timed iterations (mujoco-warp's Model/Data, invisible to torch; n/a: "
        "warp's mempool is off); "
        "device used = total - free (torch.cuda.mem_get_info) after the timed iterations, the "
        "whole card (CUDA context, torch cache, warp pool, other processes); device before = "
        "the same at the start of the part, with the parts before it freed.",
        "",
    ]
    report = "\n".join(header) + "\n" + format_table(rows) + "\n\n" + targets_block(rows) + "\n"
    for row in rows:
        if isinstance(row.get("ppo_profile"), dict):
            from pgmt.bench.profile import format_profile

            report += (f"\nProfile of one PPO iteration ({row['scene']}, {row['worlds']} envs):"
                       f"\n\n{format_profile(row['ppo_profile'])}")  # fmt: skip
    return report


def run(args: argparse.Namespace) -> int:
    rows, info = measure_rows(args)
    report = format_report(rows, info, args)
    print(report, end="")
    if args.json:
        for row in rows:
            print(json.dumps({**row, **{k: info[k] for k in ("machine", "date", "command")}}))
    if args.out is not None:
        with open(args.out, "a") as f:
            f.write(report + "\n")
    failed = any(row[k] == ERROR for row in rows for k in PHYSICS_KEYS + PPO_KEYS)
    return 1 if failed else 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(prog="python -m pgmt.bench.scale", description=__doc__)
    add_arguments(p)
    sys.exit(run(p.parse_args()))
