"""Writing a `DeployedPolicy` as an ONNX graph with metadata, reading the metadata back, and
running the graph with onnxruntime.

The graph comes from torch's TorchScript exporter (``torch.onnx.export(..., dynamo=False)``):
it needs only the ``onnx`` package, where the torch.export-based exporter needs
``onnxscript`` too (and, tried with torch 2.13 and onnxscript 0.7.2, wrote at opset 17 a
``Split`` with the opset-18 attribute ``num_outputs``, which onnxruntime refuses; at opset 18
its graph gave the same actions).
Metadata: every top-level entry of the metadata dict is one ``metadata_props`` key holding
its JSON text.
"""

from __future__ import annotations

import importlib
import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.onnx.errors import OnnxExporterWarning

from pgmt.export.module import DeployedPolicy

OPSET = 17
BATCH = "batch"
EXPORTER = "torchscript"


def _require(module: str, purpose: str):
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(f"{purpose} needs the {module!r} package: pip install {module}") from None


def export_graph(
    policy: DeployedPolicy, example: tuple[torch.Tensor, ...], path: Path, opset: int = OPSET
) -> dict[str, Any]:
    """Trace ``policy`` on ``example`` (``[B, ...]`` tensors, ``policy.input_names`` order) into
    ``path`` with a dynamic batch dimension; returns how it was exported."""
    _require("onnx", "ONNX export")
    if opset < 17:
        raise ValueError(f"opset {opset}: use 17 or later (GridSample with border padding)")
    names = list(policy.input_names)
    with warnings.catch_warnings(), torch.no_grad():
        # the modules' shape checks run once at trace time (TracerWarning), and torch marks
        # the TorchScript exporter deprecated; neither changes the graph
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        # an opset the exporter cannot write: stop at its warning, before it fails with a dump
        warnings.simplefilter("error", OnnxExporterWarning)
        try:
            torch.onnx.export(
                policy, example, str(path), input_names=names, output_names=["action"],
                dynamic_axes={n: {0: BATCH} for n in [*names, "action"]}, opset_version=opset,
                dynamo=False, do_constant_folding=True,
            )  # fmt: skip
        except OnnxExporterWarning as err:
            limit = [p for p in str(err).split(". ") if "highest" in p] or [str(err)]
            raise ValueError(
                f"opset {opset}: torch {torch.__version__}'s TorchScript exporter cannot write "
                f"it ({limit[0].strip()}); use 17 up to that"
            ) from None
    return {"exporter": EXPORTER, "opset": opset, "onnx": _require("onnx", "export").__version__}


def json_text(value: Any, indent: int | None = None) -> str:
    """Strict JSON (a non-finite float, which JSON cannot hold, written as the string
    ``"inf"``, ``"-inf"`` or ``"nan"``)."""
    return json.dumps(_finite(value), indent=indent, allow_nan=False)


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def write_metadata(path: Path, metadata: dict[str, Any], doc: str) -> None:
    """Store ``metadata`` in the model's ``metadata_props`` (one JSON value per key)."""
    onnx = _require("onnx", "ONNX metadata")
    model = onnx.load(str(path))
    del model.metadata_props[:]
    for key, value in metadata.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, json_text(value)
    model.doc_string = doc
    onnx.checker.check_model(model)
    onnx.save(model, str(path))


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The metadata `write_metadata` stored in the ONNX file at ``path``."""
    onnx = _require("onnx", "reading ONNX metadata")
    model = onnx.load(str(path), load_external_data=False)
    return {p.key: json.loads(p.value) for p in model.metadata_props}


def run_graph(path: str | Path, inputs: dict[str, np.ndarray]) -> np.ndarray:
    """``action [B, 29]`` of the ONNX graph at ``path`` on float32 ``inputs`` (onnxruntime, CPU)."""
    ort = _require("onnxruntime", "running the exported policy")
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    feed = {i.name: np.ascontiguousarray(inputs[i.name], dtype=np.float32)
            for i in session.get_inputs()}  # fmt: skip
    return session.run(["action"], feed)[0]
