"""Training cost and training curves read from a run folder's ``metrics.jsonl``.

``metrics.jsonl`` holds one JSON object per PPO iteration with the fixed diagnostic names of
`docs/interfaces.md` ("Training diagnostics"). Definitions:

- **s/iteration**: mean of ``perf/s_per_iteration`` over the iterations of the cost stage
  (default: the last stage in the file, the one that produced the evaluated checkpoint),
  skipping its first ``warmup_iterations`` (compilation, CUDA-graph capture).
- **peak VRAM** (GiB): maximum of ``perf/peak_gpu_mem_gib`` over the same iterations
  (torch's allocated peak on one GPU; the trainer logs 0 on a CPU run, which counts as not
  measured), and **card memory** (GiB): maximum of ``perf/card_mem_gib`` (the whole card in
  use: torch's cache, mujoco-warp's buffers and the CUDA context beside torch's tensors; None
  for a run from before the trainer logged it).
- **envs per GPU**: the resolved config's ``num_envs`` (one env per rank, DESIGN §9), with
  ``world_size`` recorded beside it (from the run folder's ``seeds.json`` written by
  `pgmt.rl.rundir`, else a ``world_size`` config key, else 1).
- **GPU-minutes**: the sum of ``perf/s_per_iteration`` over every iteration of the cost stage
  (warm-up included: it ran), times ``world_size``, over 60.
- **cards**: iterations of the cost stage trained on each device, from the run folder's
  ``devices.jsonl`` (`pgmt.rl.rundir.record_device`; None for a run from before it).

A value that was never logged is ``None`` ("missing"), never 0.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

CURVE_KEYS = ("episode/length_mean", "episode/timeout_rate")
"""Diagnostics copied into a result file's ``training_curves``."""


def read_metrics_jsonl(path: str | Path) -> list[dict]:
    """Rows of a ``metrics.jsonl`` file (blank lines skipped); clear error on a bad line."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: a run folder must contain metrics.jsonl")
    rows = []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as err:
            raise ValueError(f"{path}:{lineno} is not JSON ({err})") from err
        if not isinstance(row, dict):
            raise ValueError(f"{path}:{lineno} must be a JSON object, got {type(row).__name__}")
        rows.append(row)
    return rows


def _finite(values: Iterable) -> list[float]:
    out = []
    for v in values:
        if v is None:
            continue
        v = float(v)
        if math.isfinite(v):
            out.append(v)
    return out


def find_key(config: Mapping, key: str) -> object | None:
    """The value of ``key`` anywhere in a nested config dict; ``None`` if absent.

    Raises ``ValueError`` if ``key`` appears at several places with different values.
    """
    found: list = []

    def walk(node: object) -> None:
        if isinstance(node, Mapping):
            for k, v in node.items():
                if k == key and not isinstance(v, Mapping):
                    found.append(v)
                walk(v)
        elif isinstance(node, list | tuple):
            for v in node:
                walk(v)

    walk(config)
    distinct = {json.dumps(v, sort_keys=True) for v in found}
    if len(distinct) > 1:
        raise ValueError(f"config key {key!r} has conflicting values {sorted(distinct)}")
    return found[0] if found else None


def training_cost(
    rows: Sequence[Mapping],
    config: Mapping,
    stage: str | int | None = None,
    warmup_iterations: int = 1,
    world_size: int | None = None,
    devices: Sequence[Mapping] | None = None,
) -> dict:
    """Training-cost block of a result file (see the module docstring for definitions).

    ``stage`` defaults to the stage of the last row (the trainer logs e.g. ``"stage2"``).
    ``world_size`` defaults to the config's ``world_size`` key, else 1. A peak GPU memory of 0
    (the trainer's value on a CPU run) counts as not measured (``None``). ``devices``: the
    run's ``devices.jsonl`` lines (``from_iteration``, ``device``), for ``cards``.
    """
    if stage is None and rows:
        stage = rows[-1].get("stage")
    sel = [r for r in rows if r.get("stage") == stage]
    timed = sel[warmup_iterations:] if len(sel) > warmup_iterations else sel
    s_iter = _finite(r.get("perf/s_per_iteration") for r in timed)
    mem = [m for m in _finite(r.get("perf/peak_gpu_mem_gib") for r in sel) if m > 0]
    card = [m for m in _finite(r.get("perf/card_mem_gib") for r in sel) if m > 0]
    num_envs = find_key(config, "num_envs")
    if world_size is None:
        found = find_key(config, "world_size")
        world_size = 1 if found is None else int(found)
    spent = _finite(r.get("perf/s_per_iteration") for r in sel)
    return {
        "stage": stage,
        "iterations": len(sel),
        "s_per_iteration": sum(s_iter) / len(s_iter) if s_iter else None,
        "peak_gpu_mem_gib": max(mem) if mem else None,
        "card_mem_gib": max(card) if card else None,
        "envs_per_gpu": None if num_envs is None else int(num_envs),
        "world_size": int(world_size),
        "gpu_minutes": sum(spent) * int(world_size) / 60 if spent else None,
        "cards": None if devices is None else cards_by_iteration(sel, devices),
    }


def cards_by_iteration(rows: Sequence[Mapping], devices: Sequence[Mapping]) -> dict[str, int]:
    """``{device: iterations of rows it trained}``: each ``devices`` line covers its
    ``from_iteration`` up to the next line's (a resume's line replaces an earlier one from the
    same iteration on: the iterations after a lost call were trained again)."""
    starts = sorted((int(d["from_iteration"]), i, str(d["device"])) for i, d in enumerate(devices))
    out: dict[str, int] = {}
    for r in rows:
        it = int(r["iteration"])
        owner = None
        for first, _, name in starts:  # the last line starting at or before the iteration
            if first <= it:
                owner = name
        key = owner if owner is not None else "unknown"
        out[key] = out.get(key, 0) + 1
    return out


def training_curves(rows: Sequence[Mapping]) -> dict:
    """Columns ``iteration``, ``stage`` (as logged, e.g. ``"stage1"``), ``episode/length_mean``,
    ``episode/timeout_rate`` (``None`` where an iteration did not log the value), file order."""
    for i, r in enumerate(rows):
        if "iteration" not in r:
            raise ValueError(f"metrics row {i} has no 'iteration' key: {sorted(r)[:8]}")
    out: dict = {
        "iteration": [int(r["iteration"]) for r in rows],
        "stage": [r.get("stage") for r in rows],
    }
    for key in CURVE_KEYS:
        out[key] = [_finite_or_none(r.get(key)) for r in rows]
    return out


def concat_curves(parts: Sequence[Mapping]) -> dict:
    """Join the curves of several metrics files (e.g. the stage-1 run, then the stage-2 run)."""
    out: dict = {k: [] for k in ("iteration", "stage", *CURVE_KEYS)}
    for part in parts:
        for k in out:
            out[k].extend(part[k])
    return out


def global_iteration_axis(iteration: Sequence[int], stage: Sequence[str | int | None]) -> list[int]:
    """One iteration axis over both stages.

    If a later stage restarts its iteration count (its first iteration is not after the
    previous stage's last), it is shifted to continue right after it; otherwise the logged
    numbers are kept.
    """
    axis: list[int] = []
    offset = 0
    prev_stage = None
    for it, st in zip(iteration, stage, strict=True):
        if axis and st != prev_stage and it + offset <= axis[-1]:
            offset = axis[-1] + 1 - it
        axis.append(int(it) + offset)
        prev_stage = st
    return axis


def _finite_or_none(v: object) -> float | None:
    if v is None:
        return None
    f = float(v)
    return f if math.isfinite(f) else None
