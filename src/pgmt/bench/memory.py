"""``python -m pgmt.bench memory``: where the card's memory goes while a PPO trainer is built.

One markdown table, a row per point of the build of ``bench scale``'s PPO part (the same
``RunConfig``, env, policy and trainer; the env's first step is taken once on its own, to
separate its graph capture from the first iteration), on CUDA only::

    python -m pgmt.bench memory --scene terrain --worlds 15360 --compile --matmul-precision high

Columns at each point: device used = total - free (``torch.cuda.mem_get_info``: everything on
the card) and its growth since the row before; torch allocated / reserved
(``torch.cuda.memory_allocated`` / ``memory_reserved``: live tensors / what torch's caching
allocator holds); warp pool (bytes in use in warp's mempool: mujoco-warp's Model and Data);
outside = device used - torch reserved - warp pool (the CUDA context, loaded kernel modules,
library workspaces, the driver's local-memory reserve, and the two driver pools next); async
pool reserved (what the device's ``cudaMallocAsync`` pool holds, warp's allocations in use or
not); graph memory (what CUDA graphs' own allocations hold: a ``cudaMallocAsync`` captured in
a graph becomes a memory node, served from a separate driver pool); stack = the per-thread
stack limit (``cuCtxGetLimit(CU_LIMIT_STACK_SIZE)``, which the driver raises to the largest
local frame of a kernel launched so far) and local reserve = stack x SMs x the most resident
threads per SM, what the driver keeps on the card for it; card peak = device used - torch
reserved + torch's peak reserve so far (``torch.cuda.max_memory_reserved``): what the card
needed at most, which device used alone misses once torch's cache is emptied
(``--release-cache``).
"""

from __future__ import annotations

import argparse
import ctypes
import dataclasses
import datetime
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

from pgmt.bench.scale import (
    GIB,
    SCENES,
    build_ppo_env,
    build_ppo_trainer,
    device_used_gib,
    make_context,
    release_memory,
    warp_pool_used_gib,
)
from pgmt.bench.sim import _version, machine_name

CU_LIMIT_STACK_SIZE = 0  # CUlimit (cuda.h)
CU_MEMPOOL_ATTR_RESERVED_MEM_CURRENT = 5  # CUmemPool_attribute
CU_GRAPH_MEM_ATTR_RESERVED_MEM_CURRENT = 2  # CUgraphMem_attribute


@dataclasses.dataclass(frozen=True)
class Snapshot:
    """The card's memory at one point (GiB; a driver figure is None where the driver gave none).

    ``pool_reserved_gib``: what the device's stream-ordered pool (``cudaMallocAsync``, where
    warp allocates) holds, in use or not; ``graph_reserved_gib``: what CUDA graphs' own
    allocations (memory nodes of a captured ``cudaMallocAsync``) hold."""

    label: str
    device_used_gib: float
    torch_allocated_gib: float
    torch_reserved_gib: float
    warp_pool_gib: float
    stack_bytes: int | None
    pool_reserved_gib: float | None = None
    graph_reserved_gib: float | None = None
    torch_peak_reserved_gib: float | None = None

    @property
    def outside_gib(self) -> float:
        """What neither torch's allocator nor warp's pool (in use) holds."""
        return self.device_used_gib - self.torch_reserved_gib - self.warp_pool_gib

    @property
    def card_peak_gib(self) -> float | None:
        """Device used had torch held its peak reserve so far: what the card needed at most,
        the rest unchanged (None without the peak). Higher than device used where torch's
        cache was emptied since its peak (`trainer.release_cache`)."""
        if self.torch_peak_reserved_gib is None:
            return None
        return self.device_used_gib - self.torch_reserved_gib + self.torch_peak_reserved_gib


def local_reserve_gib(stack_bytes: int, sm_count: int, threads_per_sm: int) -> float:
    """GiB the driver keeps for local memory: a ``stack_bytes`` frame for every resident thread."""
    return stack_bytes * sm_count * threads_per_sm / GIB


class Driver:
    """The few CUDA driver queries torch does not expose; each gives None where it fails."""

    def __init__(self, ordinal: int) -> None:
        try:
            self._cuda = ctypes.CDLL("libcuda.so.1")
        except OSError:
            self._cuda = None
        self._device = ctypes.c_int()
        if self._cuda is not None and self._cuda.cuDeviceGet(ctypes.byref(self._device), ordinal):
            self._cuda = None

    def stack_bytes(self) -> int | None:
        """The current context's per-thread stack limit (``cuCtxGetLimit``)."""
        value = ctypes.c_size_t()
        if self._cuda is None or self._cuda.cuCtxGetLimit(ctypes.byref(value), CU_LIMIT_STACK_SIZE):
            return None
        return int(value.value)

    def pool_reserved_gib(self) -> float | None:
        """GiB the device's current stream-ordered pool holds (``cuMemPoolGetAttribute``)."""
        pool, value = ctypes.c_void_p(), ctypes.c_uint64()
        if self._cuda is None or self._cuda.cuDeviceGetMemPool(ctypes.byref(pool), self._device):
            return None
        if self._cuda.cuMemPoolGetAttribute(pool, CU_MEMPOOL_ATTR_RESERVED_MEM_CURRENT,
                                            ctypes.byref(value)):  # fmt: skip
            return None
        return value.value / GIB

    def graph_reserved_gib(self) -> float | None:
        """GiB reserved for CUDA graphs' allocations (``cuDeviceGetGraphMemAttribute``)."""
        value = ctypes.c_uint64()
        if self._cuda is None or self._cuda.cuDeviceGetGraphMemAttribute(
            self._device, CU_GRAPH_MEM_ATTR_RESERVED_MEM_CURRENT, ctypes.byref(value)
        ):
            return None
        return value.value / GIB


def snapshot(label: str, device: torch.device, driver: Driver) -> Snapshot:
    torch.cuda.synchronize(device)
    warp = warp_pool_used_gib(device)
    return Snapshot(label=label, device_used_gib=device_used_gib(device),
                    torch_allocated_gib=torch.cuda.memory_allocated(device) / GIB,
                    torch_reserved_gib=torch.cuda.memory_reserved(device) / GIB,
                    warp_pool_gib=0.0 if warp is None else warp,
                    stack_bytes=driver.stack_bytes(),
                    pool_reserved_gib=driver.pool_reserved_gib(),
                    graph_reserved_gib=driver.graph_reserved_gib(),
                    torch_peak_reserved_gib=torch.cuda.max_memory_reserved(device) / GIB)  # fmt: skip


def _gib(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.2f}"


def format_table(snapshots: list[Snapshot], sm_count: int, threads_per_sm: int) -> str:
    """Markdown table of ``snapshots`` in order, with each row's growth of device used."""
    lines = [
        "| point | device used GiB | growth GiB | torch allocated GiB | torch reserved GiB "
        "| warp pool GiB | outside GiB | async pool reserved GiB | graph memory GiB | stack KiB "
        "| local reserve GiB | card peak GiB |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    previous = 0.0
    for s in snapshots:
        if s.stack_bytes is None:
            stack, reserve = "n/a", "n/a"
        else:
            stack = f"{s.stack_bytes / 1024:.1f}"
            reserve = f"{local_reserve_gib(s.stack_bytes, sm_count, threads_per_sm):.2f}"
        lines.append(
            f"| {s.label} | {s.device_used_gib:.2f} | {s.device_used_gib - previous:+.2f} "
            f"| {s.torch_allocated_gib:.2f} | {s.torch_reserved_gib:.2f} | {s.warp_pool_gib:.2f} "
            f"| {s.outside_gib:.2f} | {_gib(s.pool_reserved_gib)} | {_gib(s.graph_reserved_gib)} "
            f"| {stack} | {reserve} | {_gib(s.card_peak_gib)} |"
        )
        previous = s.device_used_gib
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scene", choices=tuple(SCENES), default="terrain",
                        help="flat (stage-1 env and policy) or terrain (stage 2)")  # fmt: skip
    parser.add_argument("--worlds", type=int, default=15360, help="envs N")
    parser.add_argument("--iters", type=int, default=2,
                        help="PPO iterations after the warm-up one")  # fmt: skip
    parser.add_argument("--steps-per-env", type=int, default=24)
    parser.add_argument("--micro-batches", type=int, default=1, help="ppo.micro_batches")
    parser.add_argument("--matmul-precision", choices=("highest", "high"), default="highest")
    parser.add_argument("--compile", action="store_true", help="env.compile")
    parser.add_argument("--compile-model", action="store_true", help="trainer.compile_model")
    parser.add_argument("--release-cache", action="store_true", help="trainer.release_cache")
    parser.add_argument("--cuda-graphs", action=argparse.BooleanOptionalAction, default=True,
                        help="env.cuda_graphs")  # fmt: skip
    parser.add_argument("--recovery", choices=("pool", "off"), default="off",
                        help="stage 1: recovery pool (built in a temporary directory) or off")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="also print the rows as JSON lines")
    parser.add_argument("--out", type=Path, default=None, help="append the markdown to FILE")


def measure(args: argparse.Namespace, tmp_dir: Path) -> tuple[list[Snapshot], dict[str, Any]]:
    """Build ``bench scale``'s PPO part step by step, a snapshot after each step."""
    from pgmt.hardware import with_num_envs

    scale_args = argparse.Namespace(
        device="cuda", backend="mjwarp", worlds=[args.worlds], steps_per_env=args.steps_per_env,
        compile_model=args.compile_model, release_cache=args.release_cache,
        micro_batches=args.micro_batches,
        recovery=args.recovery, cuda_graphs=args.cuda_graphs, compile=args.compile,
        matmul_precision=args.matmul_precision,
    )  # fmt: skip
    ctx = make_context(scale_args, tmp_dir)
    dev = ctx.device
    torch.zeros(1, device=dev)
    driver = Driver(dev.index if dev.index is not None else torch.cuda.current_device())
    shots = [snapshot("CUDA context (torch)", dev, driver)]
    import warp as wp

    wp.init()
    shots.append(snapshot("warp initialised", dev, driver))
    cfg = with_num_envs(ctx.run_cfg, args.worlds)
    _ = ctx.ppo_motions  # loaded now, to be a point of its own
    shots.append(snapshot("motions loaded", dev, driver))
    env = build_ppo_env(ctx, cfg, args.scene)
    shots.append(snapshot("env built", dev, driver))
    env.rand_step(env.reset())  # the env's first step: eager on a side stream, then captured
    shots.append(snapshot("env's first step (segments captured)", dev, driver))
    trainer = build_ppo_trainer(ctx, cfg, args.scene, env, tmp_dir / "run")
    shots.append(snapshot("policy and trainer built", dev, driver))
    try:
        t0 = time.perf_counter()
        trainer.iterate()
        shots.append(snapshot(f"first iteration ({time.perf_counter() - t0:.0f} s)", dev, driver))
        for i in range(args.iters):
            trainer.iterate()
            shots.append(snapshot(f"iteration {i + 2}", dev, driver))
        release_memory(dev)
        shots.append(snapshot("caches released (torch empty_cache, warp pool trim)", dev, driver))
    finally:
        trainer.close()
    props = torch.cuda.get_device_properties(dev)
    info = {
        "machine": machine_name("cuda"),
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "command": "python -m pgmt.bench " + " ".join(getattr(args, "argv", ["memory"])),
        "alloc_conf": ctx.alloc_conf or "torch's defaults",
        "sm_count": props.multi_processor_count,
        "threads_per_sm": props.max_threads_per_multi_processor,
        "total_gib": props.total_memory / GIB,
        "versions": {"torch": torch.__version__, "warp": _version("warp-lang"),
                     "mujoco_warp": _version("mujoco_warp")},
    }  # fmt: skip
    return shots, info


def _check(args: argparse.Namespace) -> None:
    for name in ("worlds", "iters", "steps_per_env", "micro_batches"):
        if getattr(args, name) < 1:
            raise SystemExit(f"--{name.replace('_', '-')}={getattr(args, name)}: use >= 1")


def run(args: argparse.Namespace) -> int:
    _check(args)
    if not torch.cuda.is_available():
        raise SystemExit("bench memory measures the card: torch sees no CUDA device here")
    with tempfile.TemporaryDirectory(prefix="pgmt-bench-memory-") as tmp:
        shots, info = measure(args, Path(tmp))
    text = "\n".join([
        f"### {info['date']}, {info['machine']} ({info['total_gib']:.1f} GiB, "
        f"{info['sm_count']} SMs x {info['threads_per_sm']} threads)",
        "",
        f"Command: `{info['command']}`; allocator: {info['alloc_conf']}; "
        + ", ".join(f"{k} {v}" for k, v in info["versions"].items()),
        "",
        format_table(shots, info["sm_count"], info["threads_per_sm"]),
        "",
    ])  # fmt: skip
    print(text)
    if args.json:
        for s in shots:
            print(json.dumps(dataclasses.asdict(s)))
    if args.out is not None:
        with args.out.open("a") as f:
            f.write(text + "\n")
    sys.stdout.flush()
    return 0
