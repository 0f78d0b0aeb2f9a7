"""Rows at the control rate to processed reference frames, as `pgmt.motion.process` makes a
clip's: FK by C MuJoCo, velocities by central differences (one-sided at the stream's first
frame and, once it ends, its last), foot contacts by the clip rule over a sliding window."""

from __future__ import annotations

import numpy as np
import torch

from pgmt import quat_np as rot
from pgmt.envs.reference import ReferenceFrame
from pgmt.motion.config import MotionConfig
from pgmt.motion.process import (
    ProcessedClip,
    angular_velocity,
    foot_contacts,
    forward_kinematics,
    g1_info,
    linear_velocity,
)


class FrameProcessor:
    """Turns rows (root position, root quaternion w x y z, joint angles) at ``fps`` into
    `ReferenceFrame`\\ s. A frame is finished once the next one is known (its velocity is a
    central difference) or when the stream ends (`take` with ``final``). Contacts use the
    last ``window_frames`` frames where a clip file uses the whole clip (its ground height
    estimate and short-run merging), so a stream's labels can differ from the file's near
    changes of contact."""

    def __init__(self, fps: float, window_frames: int = 150, cfg: MotionConfig | None = None):
        if window_frames < 3:
            raise ValueError(f"window_frames={window_frames}: keep at least 3 frames")
        self.dt = 1.0 / float(fps)
        self.window_frames = window_frames
        self.contact_cfg = (cfg or MotionConfig()).contacts
        self.info = g1_info()
        self.base = 0  # stream index of the window's first frame
        self.finished = 0  # frames taken so far
        self._w: dict[str, np.ndarray] = {}  # the window: root/joint rows and their FK

    @property
    def received(self) -> int:
        """Frames added so far."""
        return self.base + (len(self._w["joint_pos"]) if self._w else 0)

    def add(self, root_pos_w: np.ndarray, root_quat_w: np.ndarray, joint_pos: np.ndarray) -> None:
        """Append rows ``[T, 3]``, ``[T, 4]`` (w x y z), ``[T, 29]``."""
        body_pos, body_quat = forward_kinematics(self.info, root_pos_w, root_quat_w, joint_pos)
        new = {"root_pos_w": root_pos_w, "joint_pos": joint_pos, "body_pos_w": body_pos,
               "body_quat_w": body_quat}  # fmt: skip
        if not self._w:
            self._w = {k: np.asarray(v, dtype=np.float64) for k, v in new.items()}
        else:
            self._w = {k: np.concatenate([self._w[k], v]) for k, v in new.items()}
        # sign continuity along the stream, as the file's processing makes it along the clip
        self._w["body_quat_w"] = rot.quat_make_continuous(self._w["body_quat_w"], axis=0)

    def take(self, final: bool = False) -> ReferenceFrame | None:
        """The frames finished since the last call (None if none): all but the newest, or
        with ``final`` (the stream ended) all."""
        upto = self.received if final else self.received - 1
        if upto <= self.finished:
            return None
        w = self._w
        n = len(w["joint_pos"])
        if n == 1:  # a one-frame stream: at rest
            lin_vel = np.zeros_like(w["body_pos_w"])
            ang_vel, joint_vel = np.zeros_like(lin_vel), np.zeros_like(w["joint_pos"])
        else:
            lin_vel = linear_velocity(w["body_pos_w"], self.dt)
            ang_vel = angular_velocity(w["body_quat_w"], self.dt)
            joint_vel = linear_velocity(w["joint_pos"], self.dt)
        contacts = foot_contacts(w["body_pos_w"], w["body_quat_w"], lin_vel, ang_vel,
                                 self.info.feet_ids, self.contact_cfg,
                                 self.info.foot_points_b)  # fmt: skip
        s = slice(self.finished - self.base, upto - self.base)
        f32 = lambda a: torch.as_tensor(np.ascontiguousarray(a[s], dtype=np.float32))  # noqa: E731
        out = ReferenceFrame(
            body_pos_w=f32(w["body_pos_w"]), body_quat_w=f32(w["body_quat_w"]),
            body_lin_vel_w=f32(lin_vel), body_ang_vel_w=f32(ang_vel),
            joint_pos=f32(w["joint_pos"]), joint_vel=f32(joint_vel),
            contacts=torch.as_tensor(contacts[s]),
        )  # fmt: skip
        self.finished = upto
        # keep the window, and the frame before the next to finish (its backward neighbour)
        drop = min(n - self.window_frames, self.finished - 1 - self.base)
        if drop > 0:
            self._w = {k: v[drop:] for k, v in w.items()}
            self.base += drop
        return out


def stream_clip(frames: ReferenceFrame, fps: float, name: str = "stream") -> ProcessedClip:
    """A clip of processed stream frames (``[T, ...]``): the env's episode bookkeeping of a
    stream-driven run (its clip 0; every reference read comes from the stream)."""
    info = g1_info()
    a = lambda t: t.numpy()  # noqa: E731
    return ProcessedClip(
        name=name, fps=float(fps), joint_pos=a(frames.joint_pos), joint_vel=a(frames.joint_vel),
        body_pos_w=a(frames.body_pos_w), body_quat_w=a(frames.body_quat_w),
        body_lin_vel_w=a(frames.body_lin_vel_w), body_ang_vel_w=a(frames.body_ang_vel_w),
        contacts=a(frames.contacts), body_names=info.body_names, joint_names=info.joint_names,
        tags=("general",), source_hash="", model_hash=info.model_hash, source_format="stream",
    )  # fmt: skip
