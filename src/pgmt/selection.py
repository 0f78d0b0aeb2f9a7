"""Env selections: long indices ``[M]`` or a bool mask ``[N]``, read and written alike.

Per-env code written with `take` and `put` runs on either form. Indices touch only the selected
rows (cheap when few envs reset, but ``mask.nonzero()`` reads the device on the host); a mask
computes every row and keeps the selected ones with ``torch.where``, so on a GPU it never waits
for the device. Values for a selection have ``rows(sel)`` rows: ``M`` for indices, ``N`` for a
mask (unselected rows are computed and dropped).
"""

from __future__ import annotations

import torch
from torch import Tensor


def is_mask(sel: Tensor) -> bool:
    """Whether ``sel`` is a bool mask (else long indices)."""
    return sel.dtype == torch.bool


def rows(sel: Tensor) -> int:
    """Number of value rows a selection takes: ``N`` for a mask, ``M`` for indices."""
    return sel.numel()


def take(buf: Tensor, sel: Tensor) -> Tensor:
    """The selection's rows of ``buf [N, ...]``: all of ``buf`` for a mask, ``buf[sel]`` else."""
    return buf if is_mask(sel) else buf[sel]


def put(buf: Tensor, sel: Tensor, value: Tensor | float) -> None:
    """Write ``value`` (rows of `take`, or a scalar) into the selected rows of ``buf`` in place.

    A mask write is one op (a kernel on CUDA, where the env does dozens a step): a masked fill
    for a scalar, else ``torch.where`` into ``buf`` itself."""
    if not is_mask(sel):
        buf[sel] = value
        return
    mask = sel.view((-1,) + (1,) * (buf.dim() - 1))
    if not isinstance(value, Tensor):
        buf.masked_fill_(mask, value)
        return
    torch.where(mask, value, buf, out=buf)
