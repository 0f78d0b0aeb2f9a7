"""A processed clip read the way the training env reads its reference, in numpy.

The clip is processed at the control rate (`pgmt.motion.process_clip`), so control step ``t``
of an episode started at frame ``f0`` reads frame ``f0 + t`` and future frame ``k`` at
``f0 + t + offset_k``; past the last frame the last one is held (evaluation's ``hold``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pgmt import quat_np as Q
from pgmt.motion.process import ProcessedClip


@dataclass(frozen=True)
class ReferenceStep:
    """The reference at one control step; bodies in `pgmt.robot.BODY_NAMES` order, clip frame."""

    body_pos_w: np.ndarray  # [B, 3] m
    body_quat_w: np.ndarray  # [B, 4] w x y z
    joint_pos: np.ndarray  # [29] rad
    contacts: np.ndarray  # [2] bool (left, right foot)
    root_yaw: float  # rad, heading of the pelvis
    fut_joint_pos: np.ndarray  # [K, 29] rad
    fut_joint_vel: np.ndarray  # [K, 29] rad/s
    fut_root_vel_h: np.ndarray  # [K, 2] m/s, planar pelvis velocity in each frame's heading frame


def planar_rotate(v_xy: np.ndarray, yaw: np.ndarray | float) -> np.ndarray:
    """Planar vectors ``[..., 2]`` rotated by ``yaw`` (rad) about z."""
    c, s = np.cos(yaw), np.sin(yaw)
    x, y = v_xy[..., 0], v_xy[..., 1]
    return np.stack((c * x - s * y, s * x + c * y), axis=-1)


class ReferenceTrack:
    """Reads a `ProcessedClip` at control steps (float64 copies of its float32 arrays)."""

    def __init__(self, clip: ProcessedClip, offsets_steps: tuple[int, ...]) -> None:
        self.clip = clip
        self.offsets = np.asarray(offsets_steps, dtype=np.int64)
        self.last = clip.num_frames - 1
        f64 = lambda a: np.asarray(a, dtype=np.float64)  # noqa: E731
        self.body_pos_w, self.body_quat_w = f64(clip.body_pos_w), f64(clip.body_quat_w)
        self.body_lin_vel_w, self.body_ang_vel_w = (
            f64(clip.body_lin_vel_w),
            f64(clip.body_ang_vel_w),
        )
        self.joint_pos, self.joint_vel = f64(clip.joint_pos), f64(clip.joint_vel)
        root_quat = self.body_quat_w[:, 0]
        self.root_yaw = Q.yaw_from_quat(root_quat)  # [F]
        self.root_vel_h = planar_rotate(self.body_lin_vel_w[:, 0, :2], -self.root_yaw)  # [F, 2]

    def frame(self, f: int) -> int:
        """Frame index ``f`` held at the clip's ends."""
        return int(min(max(f, 0), self.last))

    def at(self, f: int) -> ReferenceStep:
        """The reference at frame ``f`` with its future frames."""
        g = self.frame(f)
        fut = np.minimum(g + self.offsets, self.last)
        return ReferenceStep(
            body_pos_w=self.body_pos_w[g],
            body_quat_w=self.body_quat_w[g],
            joint_pos=self.joint_pos[g],
            contacts=np.asarray(self.clip.contacts[g], dtype=bool),
            root_yaw=float(self.root_yaw[g]),
            fut_joint_pos=self.joint_pos[fut],
            fut_joint_vel=self.joint_vel[fut],
            fut_root_vel_h=self.root_vel_h[fut],
        )
