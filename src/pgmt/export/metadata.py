"""What a deployment needs to feed an exported policy and to apply its action, as one JSON-able
dict: robot facts from `pgmt.robot`, timing from the MJCF and the trained config, observation
layouts from `pgmt.envs.observations`, the elevation-map geometry, the action -> joint-target
rule of `TrackingEnv`, and the checkpoint's identity and saved config.

Every number is read from its source module or the checkpoint; the strings only say what the
numbers mean.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import torch

import pgmt
from pgmt import robot
from pgmt.config import to_mapping
from pgmt.envs import observations as ob
from pgmt.runconfig import parse_saved

FORMAT = "pgmt-policy-onnx"
FORMAT_VERSION = 1

PROPRIO_PARTS = {
    "anchor_ori": "first two columns of R_pelvis^T R_ref_pelvis (world rotations of the robot's "
    "and the reference's pelvis), column by column: (R00, R10, R20, R01, R11, R21)",
    "ang_vel": "pelvis angular velocity in the pelvis frame (rad/s): the imu_pelvis gyro",
    "joint_pos": "q - default_joint_pos (rad), joint_names order",
    "joint_vel": "joint velocities (rad/s), joint_names order",
    "prev_action": "the previous step's action as applied (clipped; zeros at an episode start)",
}
REFERENCE_PARTS = {
    "joint_pos": "q_ref - default_joint_pos (rad) of the reference at frame k's time",
    "joint_vel": "reference joint velocities (rad/s) at frame k's time",
    "corrected_vel": "(vx, vy, 0): the reference pelvis's planar velocity in its heading frame "
    "at frame k's time (m/s), plus in stage 2 the position correction (see position_correction)",
}


def _floats(values) -> list[float]:
    return [float(v) for v in values]


def _slices(slices: dict[str, slice]) -> dict[str, list[int]]:
    return {name: [s.start, s.stop] for name, s in slices.items()}


def control_timing(decimation: int) -> dict[str, float | int]:
    """Physics step of the G1 MJCF, decimation and control step (s)."""
    physics_dt = float(robot.load_g1_model().opt.timestep)
    return {"physics_dt_s": physics_dt, "decimation": int(decimation),
            "control_dt_s": physics_dt * decimation}  # fmt: skip


def deployment_metadata(
    state: dict[str, Any],
    checkpoint: dict[str, str],
    inputs: dict[str, list[int | str]],
    normalized: list[str],
    normalizer_rule: dict[str, float] | None,
    exporter: dict[str, Any],
) -> dict[str, Any]:
    """The metadata of an exported policy.

    Args:
        state: the training checkpoint (`pgmt.export.loading.read_training_checkpoint`).
        checkpoint: ``{"path", "sha256"}`` of its file.
        inputs: graph input name -> shape (``"batch"`` first).
        normalized: the inputs the graph normalises itself.
        normalizer_rule: ``std_floor``, ``eps``, ``clip`` of the normaliser (``clip`` None:
            no clip; the rule None: no normaliser).
        exporter: how the graph was made (exporter, opset, versions).
    """
    trained = parse_saved(state["config"])
    stage = state["stage"]
    env = dataclasses.replace(trained.env, stage=stage)
    timing = control_timing(env.decimation)
    num_future, history_len = env.num_future, env.history_len
    offsets = [2**k - 1 for k in range(num_future)]  # control steps, as the env reads them
    pos_corr = None  # stage 1 tracks the reference's velocity alone
    if stage == "inject":
        pos_corr = {
            **to_mapping(env.position_correction),
            "rule": "v = v_ref + clip(g(|v_ref|) lambda_pos e_xy, +-max_correction), g the "
            "speed gate at gate_speed, e_xy the planar reference-minus-robot pelvis position "
            "in the reference heading frame (pgmt.envs.relaxation.corrected_velocity)",
        }
    meta: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "checkpoint": {
            **checkpoint,
            "stage": stage,
            "iteration": int(state["iteration"]),
            "env_steps": int(state.get("env_steps", 0)),
            "row": trained.row,
        },
        "inputs": inputs,
        "outputs": {"action": ["batch", robot.NUM_JOINTS]},
        "robot": {
            "joint_names": list(robot.JOINT_NAMES),
            "default_joint_pos": _floats(robot.DEFAULT_JOINT_POS),
            "action_scale": _floats(robot.ACTION_SCALE),
            "kp": _floats(robot.KP),
            "kd": _floats(robot.KD),
            "effort_limit": _floats(robot.EFFORT_LIMIT),
            "units": {
                "default_joint_pos": "rad",
                "action_scale": "rad per action unit",
                "kp": "N m / rad",
                "kd": "N m s / rad",
                "effort_limit": "N m",
            },
            "servo": "per joint: torque = kp (q_target - q) - kd dq, clipped to +-effort_limit "
            "(MuJoCo position actuators of the G1 MJCF), updated every physics step",
        },
        "timing": timing,
        "action": {
            "output": "action [batch, 29]: the mean of the actor's Gaussian (deterministic), "
            "the raw network action the training env receives",
            "clip": float(env.action_clip),
            "joint_targets": "q_target = default_joint_pos + action_scale * clip(action, "
            "-clip, clip) (rad, joint_names order), held for decimation physics steps; a "
            "non-finite action is replaced by 0",
            "training_delay_steps": list(env.randomization.action_delay_steps),
        },
        "observations": {
            "normalization": {
                "in_graph": list(normalized),
                "rule": normalizer_rule,
                "note": "feed raw observations: the graph applies the checkpoint's "
                "normaliser, clamp((x - mean) / (max(std, std_floor) + eps), -clip, clip) (clip "
                "null: no clamp)",
            },
            "proprio": {
                "shape": [ob.PROPRIO_DIM],
                "slices": _slices(ob.PROPRIO_SLICES),
                "parts": PROPRIO_PARTS,
            },
            "history": {
                "shape": [history_len, ob.PROPRIO_DIM],
                "length": history_len,
                "order": f"the {history_len} proprio vectors before the current one, oldest "
                "first; at an episode start every slot holds the first proprio vector",
            },
            "reference": {
                "shape": [num_future, ob.REFERENCE_DIM],
                "slices": _slices(ob.REFERENCE_SLICES),
                "parts": REFERENCE_PARTS,
                "frame_offsets_steps": offsets,
                "frame_offsets_s": [k * timing["control_dt_s"] for k in offsets],
                "frames": "frame k is the reference at t + 2^k - 1 control steps "
                "(interpolated between motion frames)",
            },
            "position_correction": pos_corr,
        },
        "config": state["config"],
        "exporter": {**exporter, "pgmt": pgmt.__version__, "torch": torch.__version__},
    }
    if stage == "inject":
        el = trained.elevation
        meta["elevation"] = {
            "shape": [el.size, el.size],
            "resolution_m": float(el.resolution_m),
            "frame": "yaw-aligned pelvis frame centred on the pelvis's xy: x_b forward "
            "(heading), y_b left, z world up",
            "cell": "elevation[r, c] is the terrain height at x_b = (c - h) * resolution_m, "
            "y_b = (r - h) * resolution_m, h = (size - 1) / 2: rows follow y_b (right to "
            "left), columns x_b (back to front), the robot at the centre cell",
            "heights": "terrain_z - pelvis_z (m): negative below the pelvis",
            "missing_value": float(el.missing_value),
        }
    return meta
