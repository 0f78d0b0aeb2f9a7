"""torch.distributed helpers for data-parallel PPO (one env per rank, gradients all-reduced).

Launch with ``torchrun --nproc_per_node=G ...``. Each rank collects with its own env and seed
(seed + rank); after every backward pass the gradients are averaged over ranks, so every rank
applies the same step and the parameters stay identical. Manual all-reduce is used instead of
``DistributedDataParallel`` because the PPO loss calls the actor and the critic (which share an
encoder) separately inside one loss module.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class DistInfo:
    """Where this process sits in the job."""

    rank: int
    """Global rank (0 when not distributed)."""
    world_size: int
    """Number of processes (1 when not distributed)."""
    local_rank: int
    """Rank on this host; selects the CUDA device."""

    @property
    def is_main(self) -> bool:
        """True on the process that logs and writes checkpoints."""
        return self.rank == 0


def is_distributed() -> bool:
    """True when a process group is initialised with more than one rank."""
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def init_distributed(backend: str | None = None) -> DistInfo:
    """Initialise the process group if launched by torchrun (``WORLD_SIZE`` > 1).

    The backend defaults to ``nccl`` when CUDA is available, else ``gloo``. Returns the
    rank information; a plain ``python`` launch returns rank 0 of 1 and initialises nothing.
    """
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    if world_size <= 1:
        return DistInfo(rank=0, world_size=1, local_rank=0)
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if not dist.is_initialized():
        if backend is None:
            backend = "nccl" if torch.cuda.is_available() else "gloo"
        if backend == "nccl":
            torch.cuda.set_device(local_rank)
        dist.init_process_group(backend=backend)
    return DistInfo(rank=dist.get_rank(), world_size=dist.get_world_size(), local_rank=local_rank)


@contextmanager
def distributed_session(backend: str | None = None) -> Iterator[DistInfo]:
    """``init_distributed`` for the length of a ``with`` block.

    A process group this call created is destroyed when the block ends, normally or by an
    exception. A gloo group left for interpreter shutdown can abort the process (SIGABRT,
    "terminate called without an active exception"), so a torchrun job would fail after its
    work was done.
    """
    created = not dist.is_initialized()
    info = init_distributed(backend)
    created = created and dist.is_initialized()
    try:
        yield info
    finally:
        if created and dist.is_initialized():
            dist.destroy_process_group()


def get_dist_info() -> DistInfo:
    """Rank information of an already initialised (or absent) process group."""
    if not (dist.is_available() and dist.is_initialized()):
        return DistInfo(rank=0, world_size=1, local_rank=0)
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    return DistInfo(rank=dist.get_rank(), world_size=dist.get_world_size(), local_rank=local_rank)


def all_reduce_mean(x: torch.Tensor) -> torch.Tensor:
    """Mean of ``x`` over ranks (returns ``x`` unchanged when not distributed)."""
    if not is_distributed():
        return x
    y = x.detach().clone()
    dist.all_reduce(y)
    return y / dist.get_world_size()


def all_reduce_gradients(params: Iterable[torch.nn.Parameter]) -> None:
    """Average ``.grad`` of ``params`` over ranks in one flat all-reduce.

    A parameter without a gradient on this rank contributes zeros (every rank must pass the
    same parameter list in the same order).
    """
    if not is_distributed():
        return
    params = list(params)
    grads = [p.grad if p.grad is not None else torch.zeros_like(p) for p in params]
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat)
    flat /= dist.get_world_size()
    offset = 0
    for p, g in zip(params, grads, strict=True):
        n = g.numel()
        p.grad = flat[offset : offset + n].view_as(p).clone()
        offset += n


def rank_spread(tensors: Iterable[torch.Tensor]) -> float:
    """Largest difference between ranks of any element of ``tensors``, compared in float64.

    0.0 when every rank holds the same values (and when not distributed). Collective: every
    rank passes tensors of the same shapes in the same order.
    """
    if not is_distributed():
        return 0.0
    flat = torch.cat([t.detach().reshape(-1).to(torch.float64) for t in tensors])
    high, low = flat.clone(), flat.clone()
    dist.all_reduce(high, op=dist.ReduceOp.MAX)
    dist.all_reduce(low, op=dist.ReduceOp.MIN)
    return float((high - low).max()) if flat.numel() else 0.0


def broadcast_module(module: torch.nn.Module, src: int = 0) -> None:
    """Copy parameters and buffers of ``module`` from rank ``src`` to every rank."""
    if not is_distributed():
        return
    for t in list(module.parameters()) + list(module.buffers()):
        dist.broadcast(t.data, src=src)
