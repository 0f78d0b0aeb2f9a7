"""Per-iteration metrics: ``metrics.jsonl`` in the run folder, wandb, and a learning-curve PNG.

wandb runs offline by default (no account needed, nothing sent anywhere); set
``WANDB_MODE=online`` (or ``disabled``) to change that. wandb cannot resume an offline run, so
each invocation of a run (a chunk between resumes) is one wandb run, named
``<run folder>@<first iteration>``, in a group named after the run folder that every chunk
shares (kept in the checkpoint); ``wandb sync`` uploads them, and the group shows them as one
curve. Online, a resume continues the same wandb run. Metric names are the fixed ones of
docs/interfaces.md ("Training diagnostics").
"""

from __future__ import annotations

import json
import math
import os
import secrets
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

METRICS_FILE = "metrics.jsonl"
CURVE_FILE = "learning_curve.png"

# Always present in every record (``None`` when a source does not provide the value).
FIXED_METRICS = (
    "iteration",
    "env_steps",
    "stage",
    "episode/length_mean",
    "episode/timeout_rate",
    "curriculum/terrain_level_mean",
    "curriculum/recovery_fraction",
    "ppo/approx_kl",
    "ppo/clip_fraction",
    "ppo/explained_variance",
    "ppo/entropy",
    "ppo/lr",
    "perf/env_steps_per_s",
    "perf/s_per_iteration",
    "perf/peak_gpu_mem_gib",
    "time/wall_s",
)


def _clean(value: Any) -> Any:
    """JSON-safe scalar: non-finite floats become ``None``."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def read_metrics(path: str | Path) -> list[dict[str, Any]]:
    """All records of a ``metrics.jsonl`` file, in order."""
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


class MetricsLogger:
    """Writes one JSON object per iteration and mirrors it to wandb.

    Args:
        run_dir: the run folder (created if missing).
        use_wandb: also log to wandb (``wandb.init(dir=run_dir, mode=$WANDB_MODE or offline)``).
        project: wandb project.
        config: resolved run config for wandb.
        wandb_id: id of the wandb run to continue online (a resumed run keeps its curve).
        wandb_group: the group every chunk of this run logs into (None: a new one).
        resume_iteration: drop records after this iteration (a resumed run rewrites them).
    """

    def __init__(
        self,
        run_dir: str | Path,
        use_wandb: bool = False,
        project: str = "pgmt",
        config: Mapping[str, Any] | None = None,
        wandb_id: str | None = None,
        wandb_group: str | None = None,
        resume_iteration: int | None = None,
    ) -> None:
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.run_dir / METRICS_FILE
        self.records: list[dict[str, Any]] = read_metrics(self.path) if self.path.exists() else []
        if resume_iteration is not None:
            self.records = [r for r in self.records if r["iteration"] <= resume_iteration]
        else:
            self.records = []
        with open(self.path, "w") as f:
            f.writelines(json.dumps(r) + "\n" for r in self.records)
        self._file = open(self.path, "a")  # noqa: SIM115 (kept open for the run)
        self._wandb = None
        if use_wandb:
            try:
                import wandb
            except ImportError:
                warnings.warn("wandb is not installed: logging to metrics.jsonl only", stacklevel=2)
                use_wandb = False
        self.wandb_group = wandb_group or f"{self.run_dir.name}-{secrets.token_hex(4)}"
        if use_wandb:
            mode = os.environ.get("WANDB_MODE", "offline")
            first = (resume_iteration or 0) + 1
            continue_online = mode == "online" and wandb_id is not None
            self._wandb = wandb.init(
                project=project,
                dir=str(self.run_dir),
                mode=mode,
                config=dict(config or {}),
                group=self.wandb_group,
                name=self.run_dir.name if continue_online else f"{self.run_dir.name}@{first}",
                id=wandb_id if continue_online else None,
                resume="allow" if continue_online else None,
            )

    @property
    def wandb_id(self) -> str | None:
        """Id of the wandb run (stored in checkpoints so a resume continues it)."""
        return None if self._wandb is None else self._wandb.id

    def log(self, metrics: Mapping[str, Any]) -> dict[str, Any]:
        """Append one iteration's record (fixed names filled with ``None`` if absent)."""
        record = dict.fromkeys(FIXED_METRICS)
        record.update({k: _clean(v) for k, v in metrics.items()})
        self._file.write(json.dumps(record) + "\n")
        self._file.flush()
        self.records.append(record)
        if self._wandb is not None:
            numeric = {k: v for k, v in record.items() if isinstance(v, int | float)}
            self._wandb.log(numeric, step=int(record["iteration"]))
        return record

    def plot(self, path: str | Path | None = None) -> Path:
        """Draw the learning curves of all records so far (PNG, matplotlib Agg)."""
        return plot_learning_curves(self.records, path or self.run_dir / CURVE_FILE)

    def close(self) -> None:
        self._file.close()
        if self._wandb is not None:
            self._wandb.finish()
            self._wandb = None


def plot_learning_curves(records: list[Mapping[str, Any]], path: str | Path) -> Path:
    """Per-group returns, episode length, timeout rate and explained variance vs env steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    steps = [r.get("env_steps") or 0 for r in records]
    panels = [
        (
            "return per group",
            sorted({k for r in records for k in r if k.startswith("episode/return/")}),
        ),
        ("episode length (steps)", ["episode/length_mean"]),
        ("timeout rate", ["episode/timeout_rate"]),
        ("explained variance", ["ppo/explained_variance"]),
    ]
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    for ax, (title, keys) in zip(axes.flat, panels, strict=True):
        for key in keys:
            pts = [
                (s, r[key]) for s, r in zip(steps, records, strict=True) if r.get(key) is not None
            ]
            if pts:
                xs, ys = zip(*pts, strict=True)
                ax.plot(xs, ys, label=key.rsplit("/", 1)[-1])
        ax.set_title(title)
        ax.set_xlabel("env steps")
        if len(keys) > 1 and ax.lines:
            ax.legend(fontsize=8)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
