"""An exported policy (`pgmt.export`) as a deployment reads it: onnxruntime and the file's
metadata, no torch."""

from __future__ import annotations

import importlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "pgmt-policy-onnx"
"""The metadata's ``format`` (written by `pgmt.export.metadata`)."""
FORMAT_VERSIONS = (1,)
"""Metadata versions this loop understands."""


class PolicyFileError(ValueError):
    """The file is no exported pgmt policy, or one this loop cannot run."""


@dataclass(frozen=True)
class DeploymentSpec:
    """What the loop needs of the metadata, named and unit-bearing."""

    stage: str
    joint_names: tuple[str, ...]
    default_joint_pos: np.ndarray  # [29] rad
    action_scale: np.ndarray  # [29] rad per action unit
    action_clip: float  # action units
    kp: np.ndarray  # [29] N m / rad
    kd: np.ndarray  # [29] N m s / rad
    effort_limit: np.ndarray  # [29] N m
    physics_dt_s: float
    decimation: int
    history_len: int
    frame_offsets_steps: tuple[int, ...]  # future reference frames, control steps
    position_correction: dict[str, Any] | None  # lambda_pos, gate_speed, max_correction
    elevation: dict[str, Any] | None  # shape, resolution_m, missing_value (stage 2)
    config: dict[str, Any]  # the training run's saved config

    @property
    def control_dt_s(self) -> float:
        return self.physics_dt_s * self.decimation


def _require(module: str):
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(
            f"the sim-to-sim loop needs {module!r}: pip install 'pgmt[export]'"
        ) from None


def _spec(meta: dict[str, Any], path: Path) -> DeploymentSpec:
    if meta.get("format") != FORMAT:
        raise PolicyFileError(
            f"{path} holds no pgmt policy metadata (format {meta.get('format')!r}): export one "
            "with python -m pgmt.export --checkpoint RUN/checkpoints/iter_N.pt --out policy.onnx"
        )
    if meta.get("format_version") not in FORMAT_VERSIONS:
        raise PolicyFileError(
            f"{path} has metadata version {meta.get('format_version')!r}; this pgmt reads "
            f"{list(FORMAT_VERSIONS)}: export the checkpoint again with this version"
        )
    rb, ob, act, timing = meta["robot"], meta["observations"], meta["action"], meta["timing"]
    arr = lambda v: np.asarray(v, dtype=np.float64)  # noqa: E731
    return DeploymentSpec(
        stage=meta["checkpoint"]["stage"],
        joint_names=tuple(rb["joint_names"]),
        default_joint_pos=arr(rb["default_joint_pos"]),
        action_scale=arr(rb["action_scale"]),
        action_clip=float(act["clip"]),
        kp=arr(rb["kp"]),
        kd=arr(rb["kd"]),
        effort_limit=arr(rb["effort_limit"]),
        physics_dt_s=float(timing["physics_dt_s"]),
        decimation=int(timing["decimation"]),
        history_len=int(ob["history"]["length"]),
        frame_offsets_steps=tuple(int(k) for k in ob["reference"]["frame_offsets_steps"]),
        position_correction=ob.get("position_correction"),
        elevation=meta.get("elevation"),
        config=meta["config"],
    )


class OnnxPolicy:
    """``act(observations) -> action [29]`` of an exported policy file, one sample at a time."""

    def __init__(self, path: str | Path) -> None:
        ort = _require("onnxruntime")
        self.path = Path(path)
        if not self.path.is_file():
            raise PolicyFileError(f"policy file {self.path} does not exist")
        try:
            options = ort.SessionOptions()
            options.intra_op_num_threads = 1  # one small batch per step: threads only cost
            self.session = ort.InferenceSession(
                str(self.path), options, providers=["CPUExecutionProvider"]
            )
        except Exception as err:  # onnxruntime raises its own classes for unreadable files
            raise PolicyFileError(f"{self.path} is not a readable ONNX model: {err}") from None
        raw = self.session.get_modelmeta().custom_metadata_map
        try:
            self.metadata = {k: json.loads(v) for k, v in raw.items()}
        except json.JSONDecodeError as err:
            raise PolicyFileError(f"{self.path}: metadata is not JSON ({err})") from None
        self.spec = _spec(self.metadata, self.path)
        self.input_names = [i.name for i in self.session.get_inputs()]

    def act(self, observations: dict[str, np.ndarray]) -> np.ndarray:
        """The deterministic action ``[29]`` for one sample's raw observations (name -> array
        without the batch axis)."""
        missing = [n for n in self.input_names if n not in observations]
        if missing:
            raise KeyError(f"the policy reads {self.input_names}; missing {missing}")
        feed = {n: np.asarray(observations[n], dtype=np.float32)[None] for n in self.input_names}
        return self.session.run(["action"], feed)[0][0].astype(np.float64)
