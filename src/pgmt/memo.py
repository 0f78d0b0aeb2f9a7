"""Module-level caches of small device constants (index tables, scales, hashes of indices)."""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import TypeVar

import torch

T = TypeVar("T")


def device_constant(cache: dict, key: Hashable, build: Callable[[], T]) -> T:
    """``cache[key]``, built by ``build()`` on first use; callers must not write to it.

    Inside ``torch.compile``-d code it is built afresh and not stored: inductor folds it into
    the graph, and a cache write there would be a side effect that the compiled code guards
    on (the next call would recompile).
    """
    if torch.compiler.is_compiling():
        return build()
    out = cache.get(key)
    if out is None:
        out = cache[key] = build()
    return out
