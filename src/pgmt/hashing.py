"""Counter-based random numbers on torch tensors: a value is a pure function of its counters.

Every seeded draw that must replay exactly (episode randomisation, observation noise, map
corruption) hashes (seed, step, purpose, index) instead of advancing a generator, so it does
not depend on batch composition, on which other envs reset, or on the device.
"""

from __future__ import annotations

import torch
from torch import Tensor

M32 = 0xFFFFFFFF
_C1 = 0x7FEB352D
_C2 = 0x846CA68B


def _mul32(x: Tensor, c: int) -> Tensor:
    """(x · c) mod 2³² for 0 <= x < 2³² in int64 without overflow: c's top bit is added as
    ``(x & 1) << 31`` (x · 2³¹ mod 2³²), the rest (< 2³¹) multiplies directly."""
    if c < (1 << 31):
        return (x * c) & M32
    return (x * (c - (1 << 31)) + ((x & 1) << 31)) & M32


def _mul32_(x: Tensor, c: int) -> Tensor:
    """`_mul32` in place on ``x`` (exact integer arithmetic: the same values); returns ``x``."""
    if c < (1 << 31):
        return x.mul_(c).bitwise_and_(M32)
    top = (x & 1).bitwise_left_shift_(31)
    return x.mul_(c - (1 << 31)).add_(top).bitwise_and_(M32)


def hash32(x: Tensor) -> Tensor:
    """lowbias32 of the low 32 bits of ``x`` (int64) -> int64 in [0, 2³²).

    ``x`` is not modified: the first mask makes a fresh tensor, which the remaining steps
    update in place (no temporaries but the shifted copies)."""
    return hash32_(x & M32)


def hash32_(x: Tensor) -> Tensor:
    """`hash32` in place on ``x`` (int64, every value already in [0, 2³²), e.g. a fresh xor of
    two hashes: the first mask would change nothing); returns ``x``."""
    x.bitwise_xor_(x >> 16)
    _mul32_(x, _C1)
    x.bitwise_xor_(x >> 15)
    _mul32_(x, _C2)
    return x.bitwise_xor_(x >> 16)


def hash32_int(x: int) -> int:
    """`hash32` of one Python int (its low 32 bits), in Python arithmetic: no tensor, so
    compiled callers fold it into a constant."""
    x &= M32
    x ^= x >> 16
    x = (x * _C1) & M32
    x ^= x >> 15
    x = (x * _C2) & M32
    return x ^ (x >> 16)


def uniform(h: Tensor) -> Tensor:
    """Float32 uniforms in [0, 1) (24-bit resolution) from 32-bit hashes."""
    return (h >> 8).to(torch.float32) * (1.0 / (1 << 24))


def uniform_open(h: Tensor) -> Tensor:
    """Float32 uniforms in (0, 1) (safe under ``log``) from 32-bit hashes."""
    return ((h >> 8).to(torch.float32) + 0.5) * (1.0 / (1 << 24))
