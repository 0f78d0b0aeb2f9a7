"""What the machine decides: device, backend, env count, CPU budgets, CUDA allocator settings."""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import MutableMapping

import torch

from pgmt.rl.distributed import get_dist_info
from pgmt.runconfig import RunConfig

log = logging.getLogger("pgmt.run")


ALLOC_CONF_VAR = "PYTORCH_CUDA_ALLOC_CONF"


def apply_cuda_alloc_conf(conf: str | None, environ: MutableMapping[str, str]) -> str | None:
    """Set ``conf`` as torch's CUDA allocator settings in ``environ`` unless the variable is
    already set there; returns the settings in effect (None: torch's defaults). Torch reads
    them once, when CUDA starts, so a change after that is refused."""
    current = environ.get(ALLOC_CONF_VAR)
    if current is not None or conf is None:
        return current
    if torch.cuda.is_initialized():
        raise RuntimeError(
            f"cuda_alloc_conf={conf!r} cannot take effect: CUDA has already started in this "
            f"process; set {ALLOC_CONF_VAR} before it starts, or pass cuda_alloc_conf=null"
        )
    environ[ALLOC_CONF_VAR] = conf
    return conf


def resolve_hardware(cfg: RunConfig) -> RunConfig:
    """Fill in ``device``, ``backend``, ``num_envs`` and budgets from what the machine has;
    set torch's float32 matmul precision."""
    device = cfg.device
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and get_dist_info().world_size > 1:
        device = f"cuda:{get_dist_info().local_rank}"  # one GPU per rank under torchrun
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise RuntimeError(f"device={device!r} but torch sees no CUDA device; use device=cpu")
    if device == "cuda":
        device = f"cuda:{torch.cuda.current_device()}"
    backend = cfg.backend
    if backend == "auto":
        backend = "mjwarp" if device.startswith("cuda") else "mujoco"
    if backend == "mujoco" and device != "cpu":
        raise ValueError(f"backend=mujoco runs on the CPU only, not device={device!r}")
    num_envs = cfg.num_envs or (8192 if device.startswith("cuda") else 64)
    on_cpu = device == "cpu"
    if on_cpu and backend == "mujoco":
        # The physics threads share the cores with torch's: oversubscribed OpenMP barriers
        # made some PPO updates 20x slower on 2 cores; one torch thread keeps them steady.
        torch.set_num_threads(1)
    torch.set_float32_matmul_precision(cfg.matmul_precision)
    budget = stage_budget_s(cfg, device)
    if on_cpu and budget and cfg.task == "train":
        log.info(
            "no GPU in use: training on the CPU (%s backend, %d envs) for at most %.1f min per "
            "stage (cpu_budget_minutes=%s; device=cuda for real training)",
            backend, num_envs, budget / 60, cfg.cpu_budget_minutes,
        )  # fmt: skip
    cfg = dataclasses.replace(cfg, device=device, backend=backend)
    return with_num_envs(cfg, num_envs)


def device_name(device: torch.device | str) -> str:
    """The card's name (``torch.cuda.get_device_name``, e.g. "NVIDIA H100 80GB HBM3"), or
    ``cpu``."""
    device = torch.device(device)
    return torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"


def stage_budget_s(cfg: RunConfig, device: str) -> float | None:
    """Wall-clock seconds after which a training stage counts as finished (CPU runs only)."""
    if device == "cpu" and cfg.cpu_budget_minutes:
        return cfg.cpu_budget_minutes * 60.0
    return None


def with_num_envs(cfg: RunConfig, num_envs: int) -> RunConfig:
    """``cfg`` with ``num_envs`` envs, written into every section that records it."""
    env = dataclasses.replace(cfg.env, num_envs=num_envs, backend=cfg.backend, device=cfg.device)
    sim = dataclasses.replace(cfg.sim, backend=cfg.backend, num_worlds=num_envs, device=cfg.device,
                              decimation=env.decimation)  # fmt: skip
    return dataclasses.replace(cfg, num_envs=num_envs, env=env, sim=sim)
