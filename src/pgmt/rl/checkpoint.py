"""Checkpoint files: save atomically, load with a stage and architecture check.

A checkpoint is one ``torch.save`` dict with ``format``, ``stage``, ``architecture``
(``{parameter or buffer name: shape}`` of the trained modules) and the training state the
trainer puts in (model, optimiser, normaliser, lr, counters, RNG states, config, env state).
"""

from __future__ import annotations

import os
import random
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

CHECKPOINT_FORMAT = 1


def architecture_signature(module: nn.Module) -> dict[str, list[int]]:
    """``{name: shape}`` of every parameter and buffer of ``module`` (its state_dict)."""
    return {k: list(v.shape) for k, v in module.state_dict().items()}


def _describe_mismatch(stored: Mapping[str, list[int]], expected: Mapping[str, list[int]]) -> str:
    missing = sorted(set(expected) - set(stored))
    unexpected = sorted(set(stored) - set(expected))
    shapes = sorted(k for k in set(stored) & set(expected) if list(stored[k]) != list(expected[k]))
    parts = []
    if missing:
        parts.append(f"missing in checkpoint: {missing[:5]}{' ...' if len(missing) > 5 else ''}")
    if unexpected:
        parts.append(f"not in this model: {unexpected[:5]}{' ...' if len(unexpected) > 5 else ''}")
    for k in shapes[:5]:
        parts.append(f"{k}: checkpoint {stored[k]} vs model {expected[k]}")
    return "; ".join(parts)


def save_checkpoint(path: str | Path, state: Mapping[str, Any]) -> Path:
    """Write ``state`` to ``path`` atomically (temporary file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"format": CHECKPOINT_FORMAT, **state}, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(
    path: str | Path,
    expected_stage: str | None = None,
    expected_architecture: Mapping[str, list[int]] | None = None,
    map_location: str | torch.device = "cpu",
) -> dict[str, Any]:
    """Load a checkpoint; refuse one of another stage or architecture with a clear message."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    state = torch.load(path, map_location=map_location, weights_only=False)
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a pgmt checkpoint (format {CHECKPOINT_FORMAT})")
    if expected_stage is not None and state.get("stage") != expected_stage:
        raise ValueError(
            f"checkpoint {path} is from stage {state.get('stage')!r}, this run is stage "
            f"{expected_stage!r}: resume only within a stage (start a new stage from the "
            "checkpoint's weights instead of resuming it)"
        )
    if expected_architecture is not None and dict(state["architecture"]) != dict(
        expected_architecture
    ):
        raise ValueError(
            f"checkpoint {path} holds a different architecture: "
            + _describe_mismatch(state["architecture"], expected_architecture)
            + " (check the model config against the run that wrote it)"
        )
    return state


def rng_state() -> dict[str, Any]:
    """RNG states of python, numpy, torch (CPU) and every visible CUDA device."""
    return {
        "python": random.getstate(),
        "numpy": np.random.get_state(),
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
    }


def set_rng_state(state: Mapping[str, Any]) -> None:
    """Restore what :func:`rng_state` captured."""
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"].cpu())
    if state["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([s.cpu() for s in state["cuda"]])
