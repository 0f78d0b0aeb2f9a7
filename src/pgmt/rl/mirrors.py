"""Opening the metric mirrors, one TorchRL logger per chunk of a run: wandb (offline unless
``WANDB_MODE=online``) and TensorBoard (``<run folder>/tensorboard/``)."""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any


def check_mirrors_installed(loggers: list[str]) -> None:
    """Refuse, before any work, mirrors whose package is missing: TorchRL's WandbLogger
    imports without wandb and fails only when a run opens it (after an evaluation, its
    report)."""
    missing = [n for n in ("wandb", "tensorboard")
               if n in loggers and importlib.util.find_spec(n) is None]  # fmt: skip
    if missing:
        raise ImportError(
            f"trainer.loggers names {missing}, not installed here: "
            f"pip install {' '.join(missing)}, or log to files only with 'trainer.loggers=[jsonl]'"
        )


def wandb_online() -> bool:
    """Whether wandb runs would send anything (``WANDB_MODE=online``; offline is the default)."""
    return os.environ.get("WANDB_MODE", "offline") == "online"


def open_wandb(run_dir: Path, chunk: str, project: str, entity: str | None, tags: list[str],
               config: Mapping[str, Any] | None, wandb_id: str | None,
               group: str | None):  # fmt: skip
    """TorchRL's WandbLogger for one ``chunk`` of the run (its first iteration, or ``report``):
    online the run ``wandb_id`` continued, offline a new run ``<folder>@<chunk>`` of ``group``."""
    check_mirrors_installed(["wandb"])  # TorchRL's logger imports without it, fails here
    from torchrl.record.loggers import WandbLogger

    mode = os.environ.get("WANDB_MODE", "offline")
    online = wandb_online() and wandb_id is not None
    return WandbLogger(
        exp_name=run_dir.name if online else f"{run_dir.name}@{chunk}", save_dir=str(run_dir),
        id=wandb_id if online else None, project=project, log_env_packages=False,
        # wandb.init keywords: offline chunks are new runs of one group; online resumes
        mode=mode, entity=entity, tags=tags, group=group, config=dict(config or {}),
        resume="allow" if online else None,
    )  # fmt: skip


def open_tensorboard(run_dir: Path, chunk: str):
    """TorchRL's TensorboardLogger writing ``run_dir/tensorboard/chunk@<chunk>``."""
    check_mirrors_installed(["tensorboard"])  # torch.utils.tensorboard needs it
    from torchrl.record.loggers import TensorboardLogger

    return TensorboardLogger(exp_name=f"chunk@{chunk}", log_dir=str(run_dir / "tensorboard"))
