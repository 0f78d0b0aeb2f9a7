"""Checkpoint files: save atomically, load with a stage and architecture check.

A checkpoint is one ``torch.save`` dict with ``format``, ``stage``, ``architecture``
(``{parameter or buffer name: shape}`` of the trained modules) and the training state the
trainer puts in (model, optimiser, normaliser, lr, counters, RNG states, config, env state):
tensors and plain Python values only, so every load is ``weights_only`` and a crafted file
cannot run code. Checkpoints written before RNG states were tensors hold numpy's MT19937 key
as an array; the loader allows exactly the numpy types of that array and nothing else.
"""

from __future__ import annotations

import os
import pickle
import random
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

CHECKPOINT_FORMAT = 1
# what a checkpoint written before RNG states were tensors needs beyond weights_only's own
# allowlist: the uint32 array numpy's MT19937 state is
_np_core = getattr(np, "_core", None) or np.core  # numpy 2 / numpy 1
LEGACY_NUMPY_GLOBALS = (np.ndarray, np.dtype, _np_core.multiarray._reconstruct,
                        np.dtypes.UInt32DType)  # fmt: skip


class UnsafeCheckpointError(ValueError):
    """A checkpoint holding objects other than tensors and plain values (nothing was run)."""


class CorruptCheckpointError(ValueError):
    """A checkpoint file that cannot be read (truncated, or not a torch file)."""


def architecture_signature(module: nn.Module) -> dict[str, list[int]]:
    """``{name: shape}`` of every parameter and buffer of ``module`` (its state_dict)."""
    return {k: list(v.shape) for k, v in module.state_dict().items()}


def describe_mismatch(stored: Mapping[str, list[int]], expected: Mapping[str, list[int]]) -> str:
    """What differs between two `architecture_signature` s: names on one side only, shapes."""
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
    try:
        with torch.serialization.safe_globals(list(LEGACY_NUMPY_GLOBALS)):
            state = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as err:
        raise UnsafeCheckpointError(
            f"checkpoint {path} holds objects other than tensors and plain values, which a "
            f"weights-only load refuses ({_first_line(err)}); nothing in it was run. pgmt "
            "writes only tensors and plain values: this file was not written by pgmt or has "
            "been altered; use a checkpoint from a source you trust"
        ) from None
    except (RuntimeError, EOFError, OSError) as err:
        raise CorruptCheckpointError(
            f"checkpoint {path} cannot be read ({_first_line(err)}); it may be truncated "
            "(a copy or a save that did not finish)"
        ) from err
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
            + describe_mismatch(state["architecture"], expected_architecture)
            + " (check the model config against the run that wrote it)"
        )
    return state


WEIGHTS_KEYS = ("stage", "architecture", "model", "normalizer", "iteration", "env_steps",
                "wall_s", "world_size", "config")  # fmt: skip
"""What a weights-only checkpoint keeps: what evaluation, play and export read."""


def write_weights_only(src: str | Path, dst: str | Path) -> Path:
    """The policy of checkpoint ``src`` without the optimiser, RNG and env states (about a
    third of the file): evaluates and exports as ``src`` does, but cannot be resumed."""
    state = load_checkpoint(src)
    kept = {k: state[k] for k in WEIGHTS_KEYS if k in state}
    return save_checkpoint(dst, {**kept, "weights_only": True, "weights_of": str(src)})


def refuse_weights_only(state: Mapping[str, Any], path: str | Path, use: str) -> None:
    """A clear error where a weights-only checkpoint is asked to ``use`` training state."""
    if state.get("weights_only"):
        raise ValueError(
            f"checkpoint {path} is weights-only (written from {state.get('weights_of')}): it "
            f"has no optimiser or RNG state to {use}; use the run's full checkpoint"
        )


def _first_line(err: BaseException) -> str:
    lines = [ln for ln in str(err).splitlines() if ln.strip()]
    hint = next((ln for ln in lines if "got <" in ln or "GLOBAL" in ln), lines[0] if lines else "")
    return hint.strip()[:200]


def rng_state() -> dict[str, Any]:
    """RNG states of python, numpy, torch (CPU) and every visible CUDA device (tensors and
    plain values: numpy's MT19937 key as an int64 tensor)."""
    kind, key, pos, has_gauss, cached = np.random.get_state()
    return {
        "python": random.getstate(),
        "numpy": {"kind": str(kind), "key": torch.from_numpy(key.astype(np.int64)),
                  "pos": int(pos), "has_gauss": int(has_gauss), "cached_gaussian": float(cached)},
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
    }  # fmt: skip


def set_rng_state(state: Mapping[str, Any]) -> None:
    """Restore what :func:`rng_state` captured (also the tuple form older checkpoints hold)."""
    random.setstate(state["python"])
    saved = state["numpy"]
    if isinstance(saved, Mapping):
        key = np.asarray(saved["key"].cpu().numpy(), dtype=np.uint32)
        saved = (saved["kind"], key, saved["pos"], saved["has_gauss"], saved["cached_gaussian"])
    np.random.set_state(saved)
    torch.set_rng_state(state["torch"].cpu())
    if state["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([s.cpu() for s in state["cuda"]])
