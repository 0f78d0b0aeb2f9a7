"""Result files: one JSON per evaluated policy (schema, builder, writer, reader, collection).

Schema (``schema_version`` = :data:`SCHEMA_VERSION`), a JSON object with

- ``schema_version`` (int), ``row`` (str: the manifest row name, e.g. ``"ours"``),
  ``kind``: ``"evaluated"`` (measured by this project) or ``"quoted"`` (numbers from a
  publication, allowed only for rows the manifest marks as quoted).
- ``kind == "evaluated"``:
  - ``checkpoint`` (str path), ``config`` (dict: the policy's resolved training config),
    ``created_utc`` (ISO time);
  - ``protocol``: ``seed``, ``episodes_per_cell``, ``families`` [str], ``levels`` [int],
    ``horizon_s``, ``horizon_steps``, ``num_episodes``;
  - ``episodes``: per-episode columns (lists of equal length ``num_episodes``, episode order):
    ``index`` (int), ``family`` (str), ``level`` (int), ``clip`` (clip name), ``motion_group``
    (str), ``completed`` (bool), ``terminated_early`` (bool), ``length_steps`` (int),
    ``body_pos_err_m``, ``body_ori_err_deg``, ``joint_rmse_rad`` (float, per-episode means over
    its active steps; see `pgmt.eval.metrics`), ``contact_tp``, ``contact_fp``, ``contact_fn``
    (int); optional ``nonflat_share``, ``ref_nonflat_share`` (float) and ``start_frame`` (int:
    the clip frame the episode started on);
  - ``aggregates``: `pgmt.eval.metrics.breakdowns` of the episodes (``overall``, ``l9``,
    ``by_family``, ``by_level``, ``by_motion_group``, ``by_family_level``,
    ``by_level_motion_group``; each block has ``episodes``, ``completed``, ``completion``,
    ``completion_ci95`` [lo, hi], pooled errors, contact counts and ``contact_f1``);
  - ``training_cost``: ``stage``, ``iterations``, ``s_per_iteration``, ``peak_gpu_mem_gib``,
    ``card_mem_gib``, ``envs_per_gpu``, ``world_size``, ``gpu_minutes``, ``cards``
    (`pgmt.eval.training`), or ``null`` if unknown;
  - ``training_curves``: columns ``iteration``, ``stage``, ``episode/length_mean``,
    ``episode/timeout_rate`` copied from the run's ``metrics.jsonl`` at collection, or ``null``;
  - optional ``motion_set``: the evaluated motions' ``id``, ``dataset``, ``tag_rules``,
    ``clips`` and ``tags`` (each clip's motion group);
  - optional ``reference_coverage``: ``sigma`` and per clip ``clips`` [{``clip``,
    ``frames_outside``, ``max_sigma``, ``worst_feature``}] (`pgmt.eval.coverage`).
- ``kind == "quoted"``: ``source`` (str citation) and ``values`` (a subset of
  :data:`VALUE_KEYS`, number or ``null``); no episodes.

The reader checks the version, every key and type, equal column lengths, that ``completed``
agrees with ``length_steps`` and ``terminated_early``, and that the stored overall aggregates
agree with the episodes (so a hand-edited number is caught).
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import yaml

from pgmt.envs.terminations import END_REASONS
from pgmt.eval.metrics import EpisodeMetrics, breakdowns, summarize
from pgmt.eval.protocol import EpisodeSpecs
from pgmt.eval.training import (
    concat_curves,
    find_key,
    read_metrics_jsonl,
    training_cost,
    training_curves,
)
from pgmt.rl.rundir import read_devices

SCHEMA_VERSION = 1

VALUE_KEYS = (
    "completion_pct",
    "l9_pct",
    "body_pos_err_m",
    "body_ori_err_deg",
    "joint_rmse_rad",
    "contact_f1",
    "s_per_iteration",
    "peak_gpu_mem_gib",
    "envs_per_gpu",
)
"""The numbers of one row of the main table (percentages in %, errors in m / deg / rad)."""

EPISODE_COLUMNS: dict[str, type] = {
    "index": int,
    "family": str,
    "level": int,
    "clip": str,
    "motion_group": str,
    "completed": bool,
    "terminated_early": bool,
    "length_steps": int,
    "body_pos_err_m": float,
    "body_ori_err_deg": float,
    "joint_rmse_rad": float,
    "contact_tp": int,
    "contact_fp": int,
    "contact_fn": int,
}
OPTIONAL_EPISODE_COLUMNS: dict[str, type] = {
    "nonflat_share": float,  # active steps with a foot in contact on non-flat ground
    "ref_nonflat_share": float,  # the placed reference's window on non-flat ground
    "start_frame": int,  # the clip frame the episode started on
    "recovery_s": float,  # back from the first push (s; null: not back): results with pushes
    "ended_by": str,  # what ended an early termination: END_REASONS joined by "+" ("": none)
    "sim_overflow": bool,  # the episode's physics lost contacts or constraint rows
}
"""Columns older result files lack (the first two: before the evaluation placed references on
the terrain; ``start_frame``: before it recorded where each episode started); ``recovery_s``
only in results of ``eval.pushes``; ``ended_by``: before the evaluation recorded why episodes
ended; ``sim_overflow``: before it recorded the episodes whose physics dropped contacts."""
NULLABLE_EPISODE_COLUMNS = frozenset({"recovery_s"})
"""columns whose episodes may hold null (no value: an episode that never recovered)"""
PROTOCOL_KEYS = (
    "seed",
    "episodes_per_cell",
    "families",
    "levels",
    "horizon_s",
    "horizon_steps",
    "num_episodes",
)
_ROW_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_UNSAFE_IN_NAME = re.compile(r"[^A-Za-z0-9_.,=+-]")


def result_stem(row: str, variant: str | None = None) -> str:
    """A result's file name without ``.json``: ``<row>`` for the row as configured, or
    ``<row>@<variant>`` for a run of it with other learning-relevant values (``variant``, the
    overrides as `pgmt.runconfig.variant_of` writes them; characters other than letters,
    digits and ``_.,=+-`` become ``_``)."""
    return row if variant is None else f"{row}@{_UNSAFE_IN_NAME.sub('_', variant)}"


class ResultFileError(ValueError):
    """A result file that does not follow the schema (the message names the file and key)."""


# --------------------------------------------------------------------------------------------
# building
# --------------------------------------------------------------------------------------------
def concat_episode_metrics(parts: Sequence[EpisodeMetrics]) -> EpisodeMetrics:
    """Join the per-batch records of consecutive batches (in episode order)."""
    if not parts:
        raise ValueError("no batches to join")
    fields = EpisodeMetrics.__dataclass_fields__
    return EpisodeMetrics(**{f: np.concatenate([getattr(p, f) for p in parts]) for f in fields})


def build_result(
    row: str,
    checkpoint: str | Path,
    config: Mapping,
    specs: EpisodeSpecs,
    metrics: EpisodeMetrics,
    clip_names: Sequence[str],
    protocol_seed: int,
    episodes_per_cell: int,
    horizon_s: float,
    horizon_steps: int,
    start_frames: np.ndarray | None = None,
    pushes: Sequence = (),
) -> dict:
    """An ``evaluated`` result from the protocol's specs and the episodes' records (same order);
    ``start_frames [E]``: each episode's first clip frame (a ``start_frame`` column);
    ``pushes``: the episodes' `pgmt.pushes.Push` es (``protocol.pushes`` and a ``recovery_s``
    column)."""
    n = len(specs)
    if len(metrics.completed) != n:
        raise ValueError(
            f"{len(metrics.completed)} episode records for {n} specs; pass all batches"
        )
    for field in ("body_pos_err_m", "body_ori_err_deg", "joint_rmse_rad"):
        bad = np.flatnonzero(~np.isfinite(getattr(metrics, field)))
        if bad.size:
            raise ValueError(
                f"{field} is not finite for episodes {specs.index[bad[:5]].tolist()}; "
                "the per-step errors passed to the accumulator contained NaN/inf"
            )
    names = np.asarray(list(clip_names), dtype=object)
    episodes = {
        "index": specs.index.tolist(),
        "family": specs.family.tolist(),
        "level": specs.level.tolist(),
        "clip": names[specs.clip_id].tolist(),
        "motion_group": specs.motion_group.tolist(),
        "completed": metrics.completed.tolist(),
        "terminated_early": metrics.terminated_early.tolist(),
        "length_steps": metrics.length_steps.tolist(),
        "body_pos_err_m": _round(metrics.body_pos_err_m),
        "body_ori_err_deg": _round(metrics.body_ori_err_deg),
        "joint_rmse_rad": _round(metrics.joint_rmse_rad),
        "contact_tp": metrics.contact_tp.tolist(),
        "contact_fp": metrics.contact_fp.tolist(),
        "contact_fn": metrics.contact_fn.tolist(),
        "nonflat_share": _round(metrics.nonflat_share),
        "ref_nonflat_share": _round(metrics.ref_nonflat_share),
        "ended_by": ["+".join(r for r, on in zip(END_REASONS, row, strict=True) if on)
                     for row in metrics.ended_by],  # fmt: skip
        "sim_overflow": metrics.sim_overflow.tolist(),
    }
    if start_frames is not None:
        episodes["start_frame"] = np.asarray(start_frames, dtype=np.int64).tolist()
    if pushes:
        episodes["recovery_s"] = [None if math.isnan(v) else v
                                  for v in _round(metrics.recovery_s)]  # fmt: skip
    result = {
        "schema_version": SCHEMA_VERSION,
        "row": row,
        "kind": "evaluated",
        "checkpoint": str(checkpoint),
        "config": _jsonable(dict(config)),
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "protocol": {
            "seed": int(protocol_seed),
            "episodes_per_cell": int(episodes_per_cell),
            "families": list(specs.families),
            "levels": list(specs.levels),
            "horizon_s": float(horizon_s),
            "horizon_steps": int(horizon_steps),
            "num_episodes": n,
        },
        "episodes": episodes,
        "aggregates": breakdowns(episodes),
        "training_cost": None,
        "training_curves": None,
    }
    if pushes:
        result["protocol"]["pushes"] = [p.as_dict() for p in pushes]
    validate_result(result)
    return result


def quoted_result(row: str, source: str, values: Mapping[str, float | None]) -> dict:
    """A ``quoted`` result (numbers cited from a publication, with its source)."""
    result = {
        "schema_version": SCHEMA_VERSION,
        "row": row,
        "kind": "quoted",
        "source": source,
        "values": {k: values.get(k) for k in VALUE_KEYS if k in values},
    }
    extra = set(values) - set(VALUE_KEYS)
    if extra:
        raise ResultFileError(
            f"quoted row {row!r}: unknown value keys {sorted(extra)}; use {VALUE_KEYS}"
        )
    validate_result(result)
    return result


def _round(a: np.ndarray) -> list[float]:
    return [float(f"{x:.7g}") for x in np.asarray(a, dtype=np.float64)]


def _jsonable(obj: object) -> object:
    """Config to plain JSON types (tuples to lists, paths and unknown objects to str)."""
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, bool | int | str) or obj is None:
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    return str(obj)


# --------------------------------------------------------------------------------------------
# table numbers
# --------------------------------------------------------------------------------------------
def table_values(result: Mapping) -> dict[str, float | None]:
    """The :data:`VALUE_KEYS` numbers of a result (``None`` = missing)."""
    if result["kind"] == "quoted":
        return {k: result["values"].get(k) for k in VALUE_KEYS}
    agg = result["aggregates"]
    overall, l9 = agg["overall"], agg["l9"]
    cost = result.get("training_cost") or {}

    def pct(x: float | None) -> float | None:
        return None if x is None else 100.0 * x

    return {
        "completion_pct": pct(overall["completion"]),
        "l9_pct": pct(l9["completion"]),
        "body_pos_err_m": overall["body_pos_err_m"],
        "body_ori_err_deg": overall["body_ori_err_deg"],
        "joint_rmse_rad": overall["joint_rmse_rad"],
        "contact_f1": overall["contact_f1"],
        "s_per_iteration": cost.get("s_per_iteration"),
        "peak_gpu_mem_gib": cost.get("peak_gpu_mem_gib"),
        "envs_per_gpu": cost.get("envs_per_gpu"),
    }


# --------------------------------------------------------------------------------------------
# validation, writing, reading
# --------------------------------------------------------------------------------------------
def _need(obj: Mapping, key: str, types: type | tuple, where: str) -> object:
    if not isinstance(obj, Mapping) or key not in obj:
        raise ResultFileError(f"{where}: missing key {key!r}")
    value = obj[key]
    if not isinstance(value, types) or (isinstance(value, bool) and bool not in _as_tuple(types)):
        raise ResultFileError(f"{where}: {key!r} must be {types}, got {type(value).__name__}")
    return value


def _as_tuple(t: type | tuple) -> tuple:
    return t if isinstance(t, tuple) else (t,)


def validate_result(result: Mapping, where: str = "result") -> None:
    """Raise :class:`ResultFileError` if ``result`` does not follow the schema."""
    version = _need(result, "schema_version", int, where)
    if version != SCHEMA_VERSION:
        raise ResultFileError(
            f"{where}: schema_version {version} != {SCHEMA_VERSION}; re-collect it with this pgmt"
        )
    row = _need(result, "row", str, where)
    if not _ROW_RE.match(row):
        raise ResultFileError(f"{where}: row name {row!r} must match {_ROW_RE.pattern}")
    variant = result.get("variant")
    if variant is not None and (not isinstance(variant, str) or not variant):
        raise ResultFileError(f"{where}: variant must be null or the overrides, got {variant!r}")
    kind = _need(result, "kind", str, where)
    if kind == "quoted":
        _need(result, "source", str, where)
        values = _need(result, "values", dict, where)
        for k, v in values.items():
            if k not in VALUE_KEYS:
                raise ResultFileError(f"{where}: quoted value {k!r} not one of {VALUE_KEYS}")
            if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
                raise ResultFileError(f"{where}: quoted value {k!r} must be a number or null")
        if "episodes" in result:
            raise ResultFileError(f"{where}: a quoted result must not carry episodes")
        return
    if kind != "evaluated":
        raise ResultFileError(f"{where}: kind {kind!r} must be 'evaluated' or 'quoted'")
    _need(result, "checkpoint", str, where)
    _need(result, "config", dict, where)
    protocol = _need(result, "protocol", dict, where)
    for key in PROTOCOL_KEYS:
        _need(
            protocol,
            key,
            (list,) if key in ("families", "levels") else (int, float),
            f"{where}.protocol",
        )
    episodes = _need(result, "episodes", dict, where)
    n = protocol["num_episodes"]
    columns = {**EPISODE_COLUMNS,
               **{c: t for c, t in OPTIONAL_EPISODE_COLUMNS.items() if c in episodes}}  # fmt: skip
    for col, typ in columns.items():
        values = _need(episodes, col, list, f"{where}.episodes")
        if len(values) != n:
            raise ResultFileError(f"{where}.episodes.{col}: {len(values)} values, num_episodes={n}")
        ok = (int, float) if typ is float else typ
        for i, v in enumerate(values):
            if v is None and col in NULLABLE_EPISODE_COLUMNS:
                continue
            if not isinstance(v, ok) or (typ is not bool and isinstance(v, bool)):
                raise ResultFileError(f"{where}.episodes.{col}[{i}] = {v!r} is not {typ.__name__}")
    steps = np.asarray(episodes["length_steps"])
    completed = np.asarray(episodes["completed"], dtype=bool)
    term = np.asarray(episodes["terminated_early"], dtype=bool)
    if n and np.any(steps < 1):
        raise ResultFileError(f"{where}: every episode needs length_steps >= 1")
    expect = (~term) & (steps == protocol["horizon_steps"])
    if not np.array_equal(completed, expect):
        i = int(np.flatnonzero(completed != expect)[0])
        raise ResultFileError(
            f"{where}: episode {i} completed={completed[i]} disagrees with terminated_early="
            f"{term[i]}, length_steps={steps[i]}, horizon_steps={protocol['horizon_steps']}"
        )
    for i, ended in enumerate(episodes.get("ended_by", ())):
        if bool(ended) != bool(term[i]) or not set(ended.split("+")) <= {"", *END_REASONS}:
            raise ResultFileError(
                f"{where}: episode {i} ended_by={ended!r} with terminated_early={term[i]}; it "
                f"names what ended an early termination, from {END_REASONS} joined by '+'"
            )
    aggregates = _need(result, "aggregates", dict, where)
    overall = _need(aggregates, "overall", dict, f"{where}.aggregates")
    fresh = summarize(episodes)
    for key in (
        "episodes",
        "completed",
        "completion",
        "body_pos_err_m",
        "joint_rmse_rad",
        "contact_f1",
    ):
        a, b = overall.get(key), fresh[key]
        if (a is None) != (b is None) or (
            a is not None and not math.isclose(a, b, rel_tol=1e-5, abs_tol=1e-9)
        ):
            raise ResultFileError(
                f"{where}: aggregates.overall.{key}={a} disagrees with episodes ({b})"
            )
    for key in ("training_cost", "training_curves"):
        if key not in result:
            raise ResultFileError(f"{where}: missing key {key!r} (null when unknown)")
        if result[key] is not None and not isinstance(result[key], dict):
            raise ResultFileError(f"{where}: {key!r} must be an object or null")
    curves = result["training_curves"]
    if curves is not None:
        lengths = {
            k: len(_need(curves, k, list, f"{where}.training_curves"))
            for k in ("iteration", "stage", "episode/length_mean", "episode/timeout_rate")
        }
        if len(set(lengths.values())) != 1:
            raise ResultFileError(f"{where}.training_curves: columns differ in length {lengths}")


def write_result(result: Mapping, path: str | Path) -> Path:
    """Validate and write ``result`` as JSON (parents created); returns the path."""
    path = Path(path)
    validate_result(result, str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(_dumps(result))
    tmp.replace(path)
    return path


def _dumps(result: Mapping) -> str:
    """JSON text: small sections indented, long columns (episodes, curves) one line each."""
    parts = []
    for key, value in result.items():
        if key in ("episodes", "training_curves") and isinstance(value, Mapping):
            cols = [
                f"  {json.dumps(k)}: {json.dumps(v, allow_nan=False, separators=(',', ':'))}"
                for k, v in value.items()
            ]
            text = "{\n" + ",\n".join(cols) + "\n }"
        else:
            text = json.dumps(value, indent=1, allow_nan=False).replace("\n", "\n ")
        parts.append(f" {json.dumps(key)}: {text}")
    return "{\n" + ",\n".join(parts) + "\n}\n"


def read_result(path: str | Path) -> dict:
    """Read and validate a result file."""
    path = Path(path)
    try:
        result = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ResultFileError(f"{path}: not valid JSON ({err})") from err
    validate_result(result, str(path))
    return result


def read_results(results_dir: str | Path) -> dict[str, dict]:
    """All ``*.json`` results of a folder by file stem (`result_stem`: the row name, or
    ``<row>@<variant>``); the file name must be the result's own stem."""
    results_dir = Path(results_dir)
    if not results_dir.is_dir():
        raise FileNotFoundError(f"results folder {results_dir} does not exist")
    out = {}
    for path in sorted(results_dir.glob("*.json")):
        result = read_result(path)
        stem = result_stem(result["row"], result.get("variant"))
        if stem != path.stem:
            raise ResultFileError(
                f"{path}: row {result['row']!r} and variant {result.get('variant')!r} do not "
                f"match the file name (expected {stem}.json)"
            )
        out[stem] = result
    return out


def collect(
    run_dir: str | Path,
    results_dir: str | Path,
    metrics_paths: Sequence[str | Path] | None = None,
    result_name: str = "eval_result.json",
    row: str | None = None,
    variant: str | None = None,
) -> Path:
    """Copy a run's result into ``results_dir/<row>.json`` (``<row>@<variant>.json`` for a
    variant, `result_stem`) with its training cost and curves.

    Reads ``run_dir/result_name``; the curves come from ``metrics_paths`` in order (default:
    ``run_dir/metrics.jsonl``; pass ``[stage1_dir/metrics.jsonl, stage2_dir/metrics.jsonl]``
    when the stages ran in separate folders) and the training cost from the last of them with
    the result's ``config`` (or that run folder's ``config.yaml`` when the result's config names
    no ``num_envs``) and the world size in its ``seeds.json``. Missing metrics leave
    ``training_cost``/``training_curves`` null.
    """
    run_dir = Path(run_dir)
    result = read_result(run_dir / result_name)
    if row is not None:
        result["row"] = row
    if variant is not None:
        result["variant"] = variant
    if metrics_paths is None:
        default = run_dir / "metrics.jsonl"
        metrics_paths = [default] if default.is_file() else []
    parts = [read_metrics_jsonl(p) for p in metrics_paths]
    if parts:
        result["training_curves"] = concat_curves([training_curves(rows) for rows in parts])
        last_run = Path(metrics_paths[-1]).parent
        config = result["config"]
        if find_key(config, "num_envs") is None and (last_run / "config.yaml").is_file():
            config = yaml.safe_load((last_run / "config.yaml").read_text()) or {}
        world_size = None
        if (last_run / "seeds.json").is_file():
            world_size = json.loads((last_run / "seeds.json").read_text()).get("world_size")
        result["training_cost"] = training_cost(parts[-1], config, world_size=world_size,
                                                devices=read_devices(last_run))  # fmt: skip
    stem = result_stem(result["row"], result.get("variant"))
    return write_result(result, Path(results_dir) / f"{stem}.json")
