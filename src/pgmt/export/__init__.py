"""Export a trained policy for deployment: one ONNX graph (observation normaliser + the actor's
mean action) with the metadata a controller needs, inside the file and as JSON beside it.

``python -m pgmt.export --checkpoint RUN/checkpoints/iter_0000100.pt --out policy.onnx``
writes ``policy.onnx`` and ``policy.json``. Graph inputs (float32, raw observations, any batch
size ``B``): ``proprio [B, 96]``, ``history [B, H, 96]``, ``reference [B, K, 61]`` and, for a
stage-2 (``inject``) policy, ``elevation [B, S, S]`` (H = 10, K = 5, S = 21 unless the run
changed them; the metadata gives the checkpoint's); output ``action [B, 29]``, the raw action
the training env receives (the metadata's ``action`` entry says how it becomes joint targets).
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from pgmt.export.loading import (
    NotACheckpointError,
    acting_policy,
    file_sha256,
    observation_shapes,
    read_training_checkpoint,
)
from pgmt.export.metadata import deployment_metadata
from pgmt.export.module import DeployedPolicy
from pgmt.export.onnx_io import (
    OPSET,
    export_graph,
    json_text,
    read_metadata,
    run_graph,
    write_metadata,
)
from pgmt.rl.normalizer import NormalizedModule

__all__ = [
    "DeployedPolicy",
    "ExportResult",
    "NotACheckpointError",
    "PARITY_TOLERANCE",
    "ParityError",
    "export_checkpoint",
    "graph_vs_torch",
    "read_metadata",
    "sample_observations",
]

PARITY_TOLERANCE = 1e-5
"""Largest |ONNX action - torch action| the export accepts on its check samples."""


class ParityError(RuntimeError):
    """The exported graph's actions differ from torch's beyond `PARITY_TOLERANCE`."""


@dataclasses.dataclass
class ExportResult:
    """What `export_checkpoint` wrote and measured."""

    onnx_path: Path
    json_path: Path
    metadata: dict[str, Any]
    max_abs_diff: float | None
    """Largest |ONNX - torch| action over the check samples (None: not checked)."""
    check_samples: int


def sample_observations(
    acting: NormalizedModule, shapes: dict[str, tuple[int, ...]], n: int, seed: int = 0
) -> TensorDict:
    """``n`` observations ``("obs", name) [n, ...]`` drawn per element from N(mean, spread)
    of the normaliser (spread = the std it divides by) where it has statistics, else N(0, 1):
    inputs of the scale the policy was trained on."""
    g = torch.Generator().manual_seed(seed)
    norm = acting.normalizer
    td = TensorDict({}, batch_size=[n])
    for name, shape in shapes.items():
        z = torch.randn(n, *shape, generator=g, dtype=torch.float64)
        key = ("obs", name)
        if norm is not None and key in norm.keys:
            mean, spread = norm.shift_scale(key, torch.float64)
            z = mean + spread * z
        td[key] = z.float()
    return td


def graph_vs_torch(
    onnx_path: str | Path, acting: NormalizedModule, observations: TensorDict, names: list[str]
) -> tuple[np.ndarray, np.ndarray]:
    """(ONNX action, torch action) ``[B, 29]`` on the same raw ``observations``; the torch one
    from ``acting`` (`load_eval_policy`'s module) under ``ExplorationType.DETERMINISTIC``."""
    feed = {name: observations["obs", name].numpy() for name in names}
    got = run_graph(onnx_path, feed)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        want = acting(observations.clone())["action"].numpy()
    return got, want


def export_checkpoint(
    checkpoint: str | Path,
    out: str | Path,
    opset: int = OPSET,
    check_samples: int = 256,
) -> ExportResult:
    """Export the acting policy of ``checkpoint`` to ``out`` (.onnx) and ``out`` with a .json
    suffix; with ``check_samples > 0`` run the graph (onnxruntime) against torch on that many
    sampled observations and raise if an action differs by more than `PARITY_TOLERANCE`."""
    checkpoint, out = Path(checkpoint), Path(out)
    if out.suffix != ".onnx":
        raise ValueError(f"output {out}: name the ONNX file *.onnx (the JSON goes beside it)")
    if not out.parent.is_dir():
        raise ValueError(f"output {out}: folder {out.parent} does not exist; create it first")
    state = read_training_checkpoint(checkpoint)
    acting = acting_policy(state)
    policy = DeployedPolicy(acting).eval()
    shapes = observation_shapes(state)
    norm = acting.normalizer
    rule = None
    if norm is not None:
        floor, eps, clip = map(float, norm.rule)
        rule = {"std_floor": floor, "eps": eps, "clip": clip if math.isfinite(clip) else None}
    # written beside the target and renamed once checked: a failed export leaves no file
    tmp = out.with_name(f".{out.name}.tmp")
    try:
        example = sample_observations(acting, shapes, 2, seed=1)
        inputs = tuple(example["obs", n] for n in policy.input_names)
        exporter = export_graph(policy, inputs, tmp, opset)
        metadata = deployment_metadata(
            state,
            checkpoint={"path": str(checkpoint), "sha256": file_sha256(checkpoint)},
            inputs={n: ["batch", *shapes[n]] for n in policy.input_names},
            normalized=[k[-1] for k in policy.normalized_keys],
            normalizer_rule=rule,
            exporter=exporter,
        )
        write_metadata(tmp, metadata, doc=__doc__.split("\n\n")[0])
        diff = None
        if check_samples > 0:
            obs = sample_observations(acting, shapes, check_samples, seed=0)
            got, want = graph_vs_torch(tmp, acting, obs, policy.input_names)
            diff = float(np.abs(got - want).max())
            if not diff <= PARITY_TOLERANCE:
                raise ParityError(
                    f"the exported graph's actions differ from torch's by up to {diff:.2e} "
                    f"(> {PARITY_TOLERANCE:g}) on {check_samples} sampled observations, so "
                    f"nothing was written to {out}; report this with the checkpoint"
                )
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    json_path = out.with_suffix(".json")
    json_path.write_text(json_text(metadata, indent=1) + "\n")
    return ExportResult(out, json_path, metadata, diff, check_samples)
