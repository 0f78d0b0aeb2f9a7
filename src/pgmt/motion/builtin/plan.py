"""`KinematicPlan`: what a clip generator specifies before IK (pelvis, feet, upper body)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from pgmt import rotations as rot
from pgmt.motion.process import RobotInfo

GRAVITY = 9.81  # m/s²


@dataclass
class KinematicPlan:
    """Targets per frame at ``fps``; legs are solved by IK, everything else is taken as given."""

    name: str
    tag: str
    fps: float
    pelvis_pos_w: np.ndarray  # [T, 3] m
    pelvis_quat_w: np.ndarray  # [T, 4] w x y z
    foot_pos_w: np.ndarray  # [T, 2, 3] ankle-roll-link origins (left, right)
    foot_quat_w: np.ndarray  # [T, 2, 4] w x y z
    joint_pos: np.ndarray  # [T, 29] rad: waist and arms as commanded; legs = IK start guess
    stance: np.ndarray  # [T, 2] bool: the foot is planted on the ground (left, right)
    foot_rot_weight: np.ndarray  # [T, 2] weight of the foot orientation in IK (1 = as position)

    @property
    def num_frames(self) -> int:
        return int(self.pelvis_pos_w.shape[0])


@dataclass(frozen=True)
class Stance:
    """Standing geometry of the G1 measured by FK at the default pose (pelvis at the origin xy)."""

    ankle_height: float
    """Height (m) of the ankle-roll-link origin above the sole when the foot is flat."""
    foot_xy: np.ndarray  # [2, 2] ankle xy of the left and right foot, pelvis frame
    foot_quat: np.ndarray  # [2, 4] ankle-link orientation when flat with heading 0
    pelvis_height: float
    """Pelvis height (m) at the default pose with flat feet on the ground."""
    straight_leg_pelvis_height: float
    """Pelvis height (m) with straight legs (all leg joints 0), feet flat on the ground."""


_STANCE: dict[str, Stance] = {}


def stance_geometry(info: RobotInfo) -> Stance:
    """`Stance` of ``info``'s model (soles at the foot sites), computed once per model."""
    if info.model_hash not in _STANCE:
        _STANCE[info.model_hash] = _measure_stance(info)
    return _STANCE[info.model_hash]


def _measure_stance(info: RobotInfo) -> Stance:
    from pgmt.robot import DEFAULT_JOINT_POS, FOOT_SITE_NAMES

    model = info.model
    data = mujoco.MjData(model)

    def put(joints):
        data.qpos[:] = 0
        data.qpos[3] = 1.0
        data.qpos[info.joint_qposadr] = joints
        mujoco.mj_kinematics(model, data)

    put(np.asarray(DEFAULT_JOINT_POS))
    feet = [info.body_ids[i] for i in info.feet_ids]
    sole_z = min(data.site(n).xpos[2] for n in FOOT_SITE_NAMES)
    ankle = np.array([data.xpos[b] for b in feet])  # [2, 3]
    quat = np.array([data.xquat[b] for b in feet])
    ankle_h = float(ankle[:, 2].mean() - sole_z)
    pelvis_h = float(-sole_z)
    put(np.zeros(len(info.joint_names)))
    straight = float(-min(data.site(n).xpos[2] for n in FOOT_SITE_NAMES))
    # a flat foot with heading 0: remove the small pitch of the default pose
    flat = rot.quat_yaw_only(torch.from_numpy(quat)).numpy()
    return Stance(
        ankle_height=ankle_h,
        foot_xy=ankle[:, :2].copy(),
        foot_quat=flat,
        pelvis_height=pelvis_h,
        straight_leg_pelvis_height=straight,
    )


def yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """Quaternions ``[..., 4]`` of headings ``yaw [...]`` (rad)."""
    return rot.quat_from_yaw(torch.as_tensor(np.asarray(yaw, dtype=np.float64))).numpy()


def euler_quat(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Quaternions ``[T, 4]`` of ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (rad)."""
    T = len(yaw)
    ax = lambda i: torch.eye(3, dtype=torch.float64)[i].expand(T, 3)  # noqa: E731
    f = lambda a: torch.as_tensor(np.asarray(a, dtype=np.float64))  # noqa: E731
    qz = rot.quat_from_axis_angle(ax(2), f(yaw))
    qy = rot.quat_from_axis_angle(ax(1), f(pitch))
    qx = rot.quat_from_axis_angle(ax(0), f(roll))
    return rot.quat_mul(qz, rot.quat_mul(qy, qx)).numpy()


def standing_plan(
    name: str,
    tag: str,
    duration_s: float,
    info: RobotInfo,
    fps: float = 50.0,
) -> KinematicPlan:
    """Both feet planted at the default stance, pelvis at the default height, default joints."""
    from pgmt.robot import DEFAULT_JOINT_POS

    st = stance_geometry(info)
    T = int(round(duration_s * fps)) + 1
    foot_pos = np.zeros((T, 2, 3))
    foot_pos[:, :, :2] = st.foot_xy
    foot_pos[:, :, 2] = st.ankle_height
    pelvis = np.zeros((T, 3))
    pelvis[:, 2] = st.pelvis_height
    return KinematicPlan(
        name=name,
        tag=tag,
        fps=fps,
        pelvis_pos_w=pelvis,
        pelvis_quat_w=np.tile([1.0, 0, 0, 0], (T, 1)),
        foot_pos_w=foot_pos,
        foot_quat_w=np.tile(st.foot_quat, (T, 1, 1)),
        joint_pos=np.tile(np.asarray(DEFAULT_JOINT_POS), (T, 1)),
        stance=np.ones((T, 2), dtype=bool),
        foot_rot_weight=np.ones((T, 2)),
    )
