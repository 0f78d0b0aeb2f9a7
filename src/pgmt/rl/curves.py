"""Learning curves against cumulative GPU-minutes, from one or more runs' ``metrics.jsonl``.

    python -m pgmt.rl.curves runs/stage1 runs/stage2 --png curves.png --csv curves.csv \\
        --label stage1 --label stage2

Each input (a run folder or its ``metrics.jsonl``) is one stage; stages are laid end to end:
the x of a later stage continues from the last GPU-minute of the one before (its own
``time/wall_s`` restarts at 0), with a labelled vertical line at each boundary.

GPU-minutes: ``time/wall_s`` is cumulative wall seconds of training (continued across resumes),
and one GPU per process is assumed, times the world size: a record's ``world_size`` field if it
has one, else ``world_size`` in the run folder's ``seeds.json`` (``pgmt.rl.rundir``), else 1.
Each record adds ``(wall_s - previous wall_s) * world_size / 60``.

Resumes: a run killed after its last checkpoint re-does those iterations after resuming, so its
file holds the old records followed by repeated ones. Whenever the iteration number does not
increase, the earlier records with iteration >= the new one are dropped: the last record of each
iteration is kept and only the resumed timeline counts for time.

The first record after each resume carries ``run/resumed`` (the trainer's tag): every env
started a fresh episode there, so its episode statistics count only the short episodes that
ended within that iteration. Such rows have ``resumed`` = 1 in the CSV and a dotted line in the
figure.

``--smooth W`` draws each curve as its running median over W iterations (centred, within a
stage, NaN gaps skipped) over the raw values drawn faint; the CSV keeps the raw values. The
median passes over the few short-episode iterations after a resume.

Panels: episode length in seconds (``episode/length_mean`` control steps x 0.02 s), return per
reward group, timeout and failure rate (shares of the episodes ended in an iteration; the rest
reached their clip's end), curriculum terrain level. ``None``/NaN values are gaps. Env steps
(as logged, per stage) are in the CSV.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pgmt.rl.logger import METRICS_FILE, read_metrics
from pgmt.rl.rundir import SEEDS_FILE

CONTROL_DT_S = 0.02
RETURN_PREFIX = "episode/return/"
BASE_COLUMNS = (
    "stage",
    "iteration",
    "env_steps",
    "gpu_minutes",
    "episode_length_s",
    "timeout_rate",
    "failure_rate",
    "terrain_level",
    "resumed",
)
PANELS = (  # (title, CSV columns; None: the return columns)
    ("episode length (s)", ("episode_length_s",)),
    ("return per group", None),
    ("timeout and failure rate", ("timeout_rate", "failure_rate")),
    ("curriculum terrain level", ("terrain_level",)),
)
LABEL_GAP = 0.1  # a resume closer than this share of the x span to the last labelled one: no label


def _number(value: Any) -> float | None:
    """A finite float, or ``None`` for None/NaN/inf."""
    if value is None or not math.isfinite(float(value)):
        return None
    return float(value)


def metrics_path(path: str | Path) -> Path:
    """``path`` itself if it is a file, else ``path/metrics.jsonl``."""
    path = Path(path)
    found = path if path.is_file() else path / METRICS_FILE
    if not found.is_file():
        raise FileNotFoundError(f"no metrics file at {found}: pass a run folder or a .jsonl file")
    return found


def drop_repeated(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Records with strictly increasing iterations, a repeat replacing all records from it on."""
    kept: list[dict[str, Any]] = []
    for record in records:
        if not isinstance(record.get("iteration"), int):
            raise ValueError(f"record without an integer 'iteration': {record!r}")
        while kept and kept[-1]["iteration"] >= record["iteration"]:
            kept.pop()
        kept.append(record)
    return kept


def run_world_size(run_dir: str | Path) -> int:
    """``world_size`` from the run folder's ``seeds.json``, 1 if the file is missing."""
    seeds = Path(run_dir) / SEEDS_FILE
    if not seeds.is_file():
        return 1
    return int(json.loads(seeds.read_text()).get("world_size", 1))


def curve_rows(
    inputs: Sequence[str | Path],
    labels: Sequence[str] | None = None,
    control_dt_s: float = CONTROL_DT_S,
) -> list[dict[str, Any]]:
    """One row (CSV column -> value or ``None``) per kept record, stages one after another.

    ``labels`` name the stages (default: the first record's ``stage``, else the file's folder).
    """
    if labels and len(labels) != len(inputs):
        raise ValueError(f"{len(labels)} labels for {len(inputs)} inputs: give one per input")
    rows: list[dict[str, Any]] = []
    offset_gpu_s = 0.0  # GPU-seconds of the stages before this one
    for i, source in enumerate(inputs):
        path = metrics_path(source)
        records = drop_repeated(read_metrics(path))
        if not records:
            raise ValueError(f"{path} holds no records: did the run log an iteration?")
        default_ws = run_world_size(path.parent)
        label = labels[i] if labels else str(records[0].get("stage") or path.parent.name)
        gpu_s, prev_wall_s = 0.0, 0.0
        for r in records:
            wall_s = _number(r.get("time/wall_s"))
            if wall_s is not None:
                gpu_s += (wall_s - prev_wall_s) * int(r.get("world_size") or default_ws)
                prev_wall_s = wall_s
            length = _number(r.get("episode/length_mean"))
            row = {
                "stage": label,
                "iteration": r["iteration"],
                "env_steps": r.get("env_steps"),
                "gpu_minutes": None if wall_s is None else (offset_gpu_s + gpu_s) / 60.0,
                "episode_length_s": None if length is None else length * control_dt_s,
                "timeout_rate": _number(r.get("episode/timeout_rate")),
                "failure_rate": _number(r.get("episode/failure_rate")),
                "terrain_level": _number(r.get("curriculum/terrain_level_mean")),
                "resumed": 1 if r.get("run/resumed") else None,
            }
            for key, value in r.items():
                if key.startswith(RETURN_PREFIX):
                    row["return_" + key[len(RETURN_PREFIX) :]] = _number(value)
            rows.append(row)
        offset_gpu_s += gpu_s
    names = [row["stage"] for row in rows]
    if len(set(names)) != len(inputs):
        raise ValueError(f"stage labels {sorted(set(names))} repeat: pass one --label per input")
    return rows


def columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The fixed columns, then ``return_<group>`` for every group present (sorted)."""
    groups = sorted({k for row in rows for k in row if k.startswith("return_")})
    return [*BASE_COLUMNS, *groups]


def write_csv(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """Write ``rows`` with a header; missing values are empty cells."""
    path = Path(path)
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        names = columns(rows)
        writer.writerow(names)
        for row in rows:
            writer.writerow(["" if row.get(n) is None else row[n] for n in names])
    return path


def running_median(values: Sequence[float], stages: Sequence[str], window: int) -> list[float]:
    """The median of the finite ``values`` in a centred window of ``window`` rows of the same
    stage (NaN where there is none); ``window`` <= 1 returns the values."""
    if window <= 1:
        return list(values)
    half = window // 2
    out = []
    for i, stage in enumerate(stages):
        near = [values[j] for j in range(max(0, i - half), min(len(values), i + half + 1))
                if stages[j] == stage and not math.isnan(values[j])]  # fmt: skip
        out.append(statistics.median(near) if near else math.nan)
    return out


def plot_curves(rows: Sequence[dict[str, Any]], png: str | Path | None = None, smooth: int = 0):
    """Four panels against GPU-minutes (matplotlib Agg); saved to ``png`` if given.

    ``smooth`` > 1: each curve is its running median over that many iterations, over the raw
    values drawn faint. Returns the figure (closed from pyplot's registry, still drawable).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def series(name: str) -> list[float]:
        return [math.nan if row.get(name) is None else float(row[name]) for row in rows]

    x = series("gpu_minutes")
    stages = [row["stage"] for row in rows]
    boundaries = []  # (last x of the stage before, label of the stage that starts)
    last_x = 0.0
    for i, row in enumerate(rows):
        if i > 0 and row["stage"] != rows[i - 1]["stage"]:
            boundaries.append((last_x, row["stage"]))
        last_x = last_x if math.isnan(x[i]) else x[i]
    resumes = [x[i] for i, row in enumerate(rows) if row.get("resumed") and not math.isnan(x[i])]
    finite_x = [v for v in x if not math.isnan(v)]
    x_span = max(finite_x) - min(finite_x) if finite_x else 0.0
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True, constrained_layout=True)
    for ax, (title, names) in zip(axes.flat, PANELS, strict=True):
        legend = names is None or len(names) > 1
        names = names or [n for n in columns(rows) if n.startswith("return_")]
        for n in names:
            label = n.removeprefix("return_").removesuffix("_rate")
            y = series(n)
            if smooth > 1:
                (raw,) = ax.plot(x, y, linewidth=0.5, alpha=0.3)
                ax.plot(x, running_median(y, stages, smooth), color=raw.get_color(), label=label)
            else:
                ax.plot(x, y, marker=".", markersize=3, label=label)
        for bx, label in boundaries:
            ax.axvline(bx, color="gray", linestyle="--", linewidth=1)
            ax.annotate(
                label,
                (bx, 1),
                xycoords=("data", "axes fraction"),
                xytext=(3, -12),
                textcoords="offset points",
                fontsize=8,
                color="gray",
            )
        labelled = None  # x of the last labelled resume
        for rx in resumes:
            ax.axvline(rx, color="gray", linestyle=":", linewidth=1)
            if labelled is not None and rx - labelled < LABEL_GAP * x_span:
                continue
            labelled = rx
            ax.annotate(
                "resume",
                (rx, 0),
                xycoords=("data", "axes fraction"),
                xytext=(3, 3),
                textcoords="offset points",
                fontsize=7,
                color="gray",
            )
        ax.set_title(title)
        if legend and names:
            ax.legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("cumulative GPU-minutes")
    if png is not None:
        fig.savefig(png, dpi=100)
    plt.close(fig)
    return fig


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m pgmt.rl.curves", description=__doc__.split("\n")[0]
    )
    parser.add_argument(
        "inputs", nargs="+", help="run folders or metrics.jsonl files, one per stage"
    )
    parser.add_argument("--png", required=True, help="output figure")
    parser.add_argument("--csv", required=True, help="output table")
    parser.add_argument("--label", action="append", help="stage name, once per input")
    parser.add_argument("--control-dt", type=float, default=CONTROL_DT_S, help="control step (s)")
    parser.add_argument("--smooth", type=int, default=0, metavar="W",
                        help="figure: running median over W iterations (0: raw values only)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.smooth < 0:
        parser.error(f"--smooth {args.smooth}: give a window of 0 (off) or more iterations")
    rows = curve_rows(args.inputs, args.label, args.control_dt)
    write_csv(rows, args.csv)
    plot_curves(rows, args.png, smooth=args.smooth)
    print(f"{len(rows)} rows -> {args.csv}, {args.png}")


if __name__ == "__main__":
    main()
