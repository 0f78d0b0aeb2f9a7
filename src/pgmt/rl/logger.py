"""Per-iteration metrics: ``metrics.jsonl`` in the run folder (canonical), mirrored to wandb
and TensorBoard through TorchRL's loggers, and a learning-curve PNG.

The mirrors put env steps on the x-axis. wandb runs offline by default (no account needed,
nothing sent anywhere); set ``WANDB_MODE=online`` (or ``disabled``) to change that. wandb
cannot resume an offline run, so each invocation of a run (a chunk between resumes) is one
wandb run, named ``<run folder>@<first iteration>``, in a group named after the run folder that
every chunk shares (kept in the checkpoint); ``wandb sync`` uploads them, and the group shows
them as one curve. Online, a resume continues the same wandb run. TensorBoard writes event
files under ``<run folder>/tensorboard/``. Metric names are the fixed ones of
docs/interfaces.md ("Training diagnostics").
"""

from __future__ import annotations

import json
import math
import secrets
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pgmt.rl.media import Media
from pgmt.rl.mirrors import open_tensorboard, open_wandb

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
    "perf/card_mem_gib",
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
    """Writes one JSON object per iteration and mirrors it to the other ``loggers``.

    Args:
        run_dir: the run folder (created if missing).
        loggers: names of `pgmt.rl.config.LOGGERS`; ``jsonl`` is always written.
        project, entity, tags: the wandb run's project, entity (None: the default) and tags.
        config: resolved run config for wandb.
        wandb_id: id of the wandb run to continue online (a resumed run keeps its curve).
        wandb_group: the group every chunk of this run logs into (None: a new one).
        resume_iteration: drop records after this iteration (a resumed run rewrites them).
    """

    def __init__(
        self,
        run_dir: str | Path,
        loggers: Sequence[str] = ("jsonl",),
        project: str = "pgmt",
        config: Mapping[str, Any] | None = None,
        wandb_id: str | None = None,
        wandb_group: str | None = None,
        resume_iteration: int | None = None,
        entity: str | None = None,
        tags: Sequence[str] = (),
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
        self._wandb = None  # TorchRL's WandbLogger
        self._tensorboard = None  # TorchRL's TensorboardLogger
        self.wandb_group = wandb_group or f"{self.run_dir.name}-{secrets.token_hex(4)}"
        chunk = str((resume_iteration or 0) + 1)  # the first iteration this chunk logs
        if "wandb" in loggers:
            self._wandb = open_wandb(self.run_dir, chunk, project, entity, list(tags), config,
                                     wandb_id, self.wandb_group)  # fmt: skip
        if "tensorboard" in loggers:
            self._tensorboard = open_tensorboard(self.run_dir, chunk)
        self.media = Media(
            None if self._wandb is None else self._wandb.experiment,
            None if self._tensorboard is None else self._tensorboard.experiment,
        )
        """figures, tables and (online) artifacts into the same mirrors"""

    @property
    def wandb_id(self) -> str | None:
        """Id of the wandb run (stored in checkpoints so a resume continues it)."""
        return None if self._wandb is None else self._wandb.experiment.id

    def log(self, metrics: Mapping[str, Any]) -> dict[str, Any]:
        """Append one iteration's record (fixed names filled with ``None`` if absent)."""
        record = dict.fromkeys(FIXED_METRICS)
        record.update({k: _clean(v) for k, v in metrics.items()})
        self._file.write(json.dumps(record) + "\n")
        self._file.flush()
        self.records.append(record)
        numeric = {k: v for k, v in record.items()
                   if isinstance(v, int | float) and not isinstance(v, bool)}  # fmt: skip
        step = int(record.get("env_steps") or 0)  # the mirrors' x-axis
        if self._wandb is not None:
            self._wandb.log_metrics(numeric, step=step)
        if self._tensorboard is not None:
            for key, value in numeric.items():
                self._tensorboard.log_scalar(key, value, step=step)
        return record

    def plot(self, path: str | Path | None = None) -> Path:
        """Draw the learning curves of all records so far (PNG, matplotlib Agg), and show the
        picture in the mirrors (``curves/learning_curve``) at the last record's env step."""
        out = plot_learning_curves(self.records, path or self.run_dir / CURVE_FILE)
        if self.records:
            self.media.image("curves/learning_curve", out, int(self.records[-1]["env_steps"] or 0))
        return out

    def close(self) -> None:
        self._file.close()
        if self._wandb is not None:
            self._wandb.experiment.finish()
            self._wandb = None
        if self._tensorboard is not None:
            self._tensorboard.experiment.close()
            self._tensorboard = None
        self.media = Media()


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
