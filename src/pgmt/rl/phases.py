"""Where a training iteration's time goes: seconds between marks, on the device's clock."""

from __future__ import annotations

import time

import torch


class PhaseClock:
    """Marks the end of each phase of one iteration; `seconds` gives each phase's duration.

    On the CPU: wall time between marks. On CUDA: CUDA events recorded on the current stream,
    so a phase is charged for the kernels it queued even when the host has moved on (a host
    clock would charge them to whichever later phase first waits for the device); reading them
    waits only for the last mark, not for work queued after it.
    """

    def __init__(self, device: torch.device) -> None:
        self._cuda = device.type == "cuda"
        self._names: list[str] = []
        self._marks = [self._now()]

    def _now(self):
        if not self._cuda:
            return time.perf_counter()
        event = torch.cuda.Event(enable_timing=True)
        event.record()
        return event

    def mark(self, name: str) -> None:
        """The phase ``name`` ends now (it began at the previous mark or at construction)."""
        self._names.append(name)
        self._marks.append(self._now())

    def seconds(self) -> dict[str, float]:
        """``{phase name: seconds}`` in the order marked."""
        pairs = zip(self._marks[:-1], self._marks[1:], strict=True)
        if self._cuda:
            self._marks[-1].synchronize()
            gaps = [start.elapsed_time(end) / 1e3 for start, end in pairs]
        else:
            gaps = [end - start for start, end in pairs]
        return dict(zip(self._names, gaps, strict=True))
