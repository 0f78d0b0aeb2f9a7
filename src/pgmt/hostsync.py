"""Finding host reads of tensor values: on a GPU each one waits for the device to catch up.

`HostReads` is a dispatch mode that records every torch op that hands a tensor's values to
Python or sizes an output by its data (``.item()``/``bool()``/``int()``, ``nonzero``, boolean
indexing, ``unique``, ...), and every tensor built from Python data (``torch.tensor``,
``torch.as_tensor``: on a GPU a host-to-device copy, which synchronises too). It works on any
device, so a CPU run shows which calls of a code path would synchronise on CUDA. On CUDA, ``torch.cuda.set_sync_debug_mode("error")`` (used by
`no_cuda_sync`) is the ground truth; this mode also names the Python line of each read.
"""

from __future__ import annotations

import contextlib
import traceback
from collections import Counter
from collections.abc import Iterator

import torch
from torch.utils._python_dispatch import TorchDispatchMode

HOST_READ_OPS = frozenset({
    "_local_scalar_dense",  # .item(), bool(t), int(t), float(t), if t: ...
    "is_nonzero",
    "equal",
    "nonzero",  # also behind boolean-mask indexing
    "nonzero_static",
    "masked_select",
    "_unique",
    "_unique2",
    "unique_dim",
    "unique_consecutive",
    "repeat_interleave",  # without output_size
})  # fmt: skip
"""``aten`` op names whose result depends on reading device data on the host."""

MASK_INDEX_OPS = frozenset({"index", "index_put", "index_put_", "_index_put_impl_"})
"""Indexing ops that read the host when an index is a bool mask (``x[mask]``, ``x[mask] = v``)."""


def _has_bool_index(args) -> bool:
    indices = args[1] if len(args) > 1 else ()
    return any(
        isinstance(i, torch.Tensor) and i.dtype in (torch.bool, torch.uint8) for i in indices or ()
    )


class HostReads(TorchDispatchMode):
    """Counts host-reading ops run inside ``with HostReads() as reads:``.

    ``reads.count`` is the total; ``reads.sites`` counts ``(op, "file:line")`` of the innermost
    caller frame under ``src/pgmt`` (or the innermost Python frame when none is).
    """

    def __init__(self) -> None:
        super().__init__()
        self.count = 0
        self.sites: Counter[tuple[str, str]] = Counter()
        self._saved: dict[str, object] = {}

    def _record(self, op: str) -> None:
        self.count += 1
        self.sites[(op, _caller())] += 1

    def __enter__(self):
        for name in ("tensor", "as_tensor"):
            original = getattr(torch, name)
            self._saved[name] = original

            def built(*args, _original=original, _name=name, **kwargs):
                self._record(f"torch.{_name}")
                return _original(*args, **kwargs)

            setattr(torch, name, built)
        return super().__enter__()

    def __exit__(self, *exc):
        for name, original in self._saved.items():
            setattr(torch, name, original)
        return super().__exit__(*exc)

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        name = func._schema.name.split("::")[-1]
        if name in HOST_READ_OPS or (name in MASK_INDEX_OPS and _has_bool_index(args)):
            self._record(name)
        return func(*args, **(kwargs or {}))

    def report(self) -> str:
        """One line per site, most frequent first."""
        return "\n".join(f"{n:6d}  {op:<20s} {site}" for (op, site), n in self.sites.most_common())


def _caller() -> str:
    """``file:line`` of the innermost frame outside torch and this module (under src/pgmt
    when there is one)."""
    frames = [
        f for f in traceback.extract_stack()
        if "/torch/" not in f.filename and not f.filename.endswith("hostsync.py")
    ]  # fmt: skip
    ours = [f for f in frames if "/pgmt/" in f.filename]
    f = (ours or frames)[-1]
    return f"{f.filename.rsplit('/src/', 1)[-1]}:{f.lineno}"


@contextlib.contextmanager
def no_cuda_sync(device: torch.device) -> Iterator[None]:
    """On CUDA: any synchronising call inside raises (torch's sync debug mode ``error``)."""
    if torch.device(device).type != "cuda":
        yield
        return
    previous = torch.cuda.get_sync_debug_mode()
    torch.cuda.set_sync_debug_mode("error")
    try:
        yield
    finally:
        torch.cuda.set_sync_debug_mode(previous)
