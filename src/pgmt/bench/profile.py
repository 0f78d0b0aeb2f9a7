"""Where a step's time goes: a few calls of a step function under the torch profiler.

On CUDA the summary says whether the step is bound by the device or by the host. The device's
busy time (the summed durations of its kernels, warp's and those replayed from CUDA graphs
included) is compared with the wall time of steps that are not synchronised one by one. A busy
fraction near 1 means the device is the limit; a low one means the host (Python, launches)
leaves the device idle, or that kernels went unrecorded. mujoco-warp runs its solver
iterations in a conditional graph node, and on an H100 the trace of an env step at 8192 worlds
had ~5 ms of holes inside its ~15 ms of physics, most likely those unrecorded iterations
(`benchmarks/RESULTS.md`). With the mjwarp physics in the step, take the busy time as a lower
bound. On the CPU the summary lists the ops by their own CPU time.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import torch
from torch.autograd import DeviceType
from torch.profiler import ProfilerActivity, profile


def profile_steps(
    step: Callable[[], None],
    steps: int,
    device: torch.device,
    top: int = 12,
    trace: str | Path | None = None,
) -> dict[str, object]:
    """Run ``step()`` ``steps`` times under the profiler (one untimed call first).

    Returns ``wall_ms_per_step`` (one sync after the last step) and ``top`` = rows ``(name,
    calls per step, ms per step)``. On CUDA the rows are kernels by device time, and the summary
    adds ``device_busy_ms_per_step``, ``device_busy_fraction`` and ``kernels_per_step``. On the
    CPU the rows are ops by self CPU time. ``trace``: also write a Chrome trace there.
    """
    if steps < 1:
        raise ValueError(f"steps={steps} must be >= 1")
    cuda = device.type == "cuda"
    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if cuda else [])
    step()  # anything lazy (compilation, capture) happens outside the profile
    if cuda:
        torch.cuda.synchronize(device)
    with profile(activities=activities) as prof:
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        if cuda:
            torch.cuda.synchronize(device)
        wall_s = time.perf_counter() - t0
    if trace is not None:
        prof.export_chrome_trace(str(trace))
    summary: dict[str, object] = {"steps": steps, "wall_ms_per_step": 1e3 * wall_s / steps}
    if cuda:
        kernels = [e for e in prof.events() if e.device_type == DeviceType.CUDA]
        busy_us = sum(e.time_range.elapsed_us() for e in kernels)
        by_name: dict[str, list[float]] = {}
        for e in kernels:
            calls_us = by_name.setdefault(e.name, [0, 0.0])
            calls_us[0] += 1
            calls_us[1] += e.time_range.elapsed_us()
        rows = sorted(by_name.items(), key=lambda kv: -kv[1][1])[:top]
        summary.update(
            device_busy_ms_per_step=busy_us / 1e3 / steps,
            device_busy_fraction=busy_us / 1e6 / wall_s,
            kernels_per_step=len(kernels) / steps,
            top=[(name, calls / steps, us / 1e3 / steps) for name, (calls, us) in rows],
        )
    else:
        ops = sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)
        summary["top"] = [
            (e.key, e.count / steps, e.self_cpu_time_total / 1e3 / steps) for e in ops[:top]
        ]
    return summary


def format_profile(summary: dict[str, object]) -> str:
    """The summary as text: its figures, then a markdown table of the top rows."""
    lines = [
        f"{k}: {v:,.3f}" if isinstance(v, float) else f"{k}: {v}"
        for k, v in summary.items()
        if k != "top"
    ]
    what = "kernel" if "kernels_per_step" in summary else "op (self CPU time)"
    lines += ["", f"| {what} | calls/step | ms/step |", "|---|---|---|"]
    for name, calls, ms in summary["top"]:
        short = (name if len(name) <= 90 else name[:87] + "...").replace("|", "\\|")
        lines.append(f"| `{short}` | {calls:.1f} | {ms:.3f} |")
    return "\n".join(lines) + "\n"
