"""What a person looks at, in the metric mirrors (wandb, TensorBoard): figures, videos, tables,
and with ``WANDB_MODE=online`` files as wandb artifacts.

``metrics.jsonl`` stays the record of the numbers. A training chunk's `MetricsLogger` logs the
learning-curve PNG each time it draws it and, online, every checkpoint it saves as a version of
one ``model`` artifact; the end of a run (`run_report`) adds the final video, the evaluation's
per-family table and, online, the final checkpoint's ONNX export. Offline no artifact is made:
it would copy each checkpoint into the wandb folder. TensorBoard gets the figures and the tables
(as markdown text); it shows no videos (its video summary needs moviepy).
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from pgmt.rl.mirrors import open_tensorboard, open_wandb, wandb_online


def artifact_name(text: str) -> str:
    """``text`` with what wandb refuses in an artifact name (anything but ``[A-Za-z0-9._-]``)
    replaced by ``-``."""
    return re.sub(r"[^A-Za-z0-9._-]", "-", text)


class Media:
    """Figures, videos, tables and artifacts into a wandb run and a TensorBoard writer (either
    may be None: nothing goes there)."""

    def __init__(self, wandb_run=None, tensorboard_writer=None) -> None:
        self.wandb_run, self.tensorboard = wandb_run, tensorboard_writer

    def image(self, key: str, path: str | Path, step: int) -> None:
        """The picture at ``path`` (PNG) under ``key`` at env step ``step``."""
        if self.wandb_run is not None:
            import wandb

            self.wandb_run.log({key: wandb.Image(str(path))}, step=step)
        if self.tensorboard is not None:
            import matplotlib.image as mpimg

            pixels = mpimg.imread(str(path))[..., :3]  # [H, W, 3] in [0, 1]
            self.tensorboard.add_image(key, pixels, step, dataformats="HWC")

    def video(self, key: str, path: str | Path, step: int) -> None:
        """The video file at ``path`` (.mp4 / .gif) under ``key`` (wandb only)."""
        if self.wandb_run is not None:
            import wandb

            fmt = Path(path).suffix.lstrip(".").lower()
            self.wandb_run.log({key: wandb.Video(str(path), format=fmt)}, step=step)

    def table(self, key: str, columns: Sequence[str], rows: Sequence[Sequence[Any]],
              step: int) -> None:  # fmt: skip
        """A table (``rows`` of ``columns`` values) under ``key``."""
        if self.wandb_run is not None:
            import wandb

            self.wandb_run.log({key: wandb.Table(columns=list(columns),
                                                 data=[list(r) for r in rows])}, step=step)  # fmt: skip
        if self.tensorboard is not None:
            lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
            lines += ["| " + " | ".join(_cell(v) for v in r) + " |" for r in rows]
            self.tensorboard.add_text(key, "\n".join(lines), step)

    def artifact(self, path: str | Path, name: str, kind: str,
                 metadata: Mapping[str, Any] | None = None) -> bool:  # fmt: skip
        """Upload ``path`` as a new version of the wandb artifact ``name`` of type ``kind``
        (online only); returns whether it did."""
        if self.wandb_run is None or not wandb_online():
            return False
        import wandb

        art = wandb.Artifact(artifact_name(name), type=kind, metadata=dict(metadata or {}))
        art.add_file(str(path))
        self.wandb_run.log_artifact(art)
        return True


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return "" if value is None else str(value)


def family_table(result: Mapping[str, Any]) -> tuple[list[str], list[list[Any]]]:
    """Columns and rows (one per terrain family, then ``all``) of an evaluation result's
    completion (with its 95% interval) and pooled errors."""
    agg = result["aggregates"]
    columns = ["family", "episodes", "completion", "ci95_low", "ci95_high", "body_pos_err_m",
               "body_ori_err_deg", "joint_rmse_rad", "contact_f1"]  # fmt: skip
    blocks = [*agg["by_family"].items(), ("all", agg["overall"])]
    rows = [[name, b["episodes"], b["completion"], *b["completion_ci95"], b["body_pos_err_m"],
             b["body_ori_err_deg"], b["joint_rmse_rad"], b["contact_f1"]]
            for name, b in blocks]  # fmt: skip
    return columns, rows


@contextmanager
def run_report(
    run_dir: Path,
    loggers: Sequence[str],
    state: Mapping[str, Any],
    project: str = "pgmt",
    entity: str | None = None,
    tags: Sequence[str] = (),
    group: str | None = None,
) -> Iterator[Media]:
    """`Media` for a finished run's outputs, logged at its final env step: online into the
    checkpoint's wandb run (``state["wandb_id"]``), offline into a run ``<folder>@report`` of
    ``group`` (None: the checkpoint's group); TensorBoard into ``tensorboard/report``."""
    wb = tb = None
    try:
        if "wandb" in loggers:
            wb = open_wandb(run_dir, "report", project, entity, list(tags), state.get("config"),
                            state.get("wandb_id"), group or state.get("wandb_group"))  # fmt: skip
        if "tensorboard" in loggers:
            tb = open_tensorboard(run_dir, "report")
        yield Media(None if wb is None else wb.experiment, None if tb is None else tb.experiment)
    finally:
        if wb is not None:
            wb.experiment.finish()
        if tb is not None:
            tb.experiment.close()
