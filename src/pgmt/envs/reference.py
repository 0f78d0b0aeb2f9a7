"""Reference read-out per control step: the current frame's full state plus K future frames.

Future frames sit at t + 2^k − 1 control steps. When the motion rate is an integer multiple
of the control rate (the default: both 50 Hz), frames are gathered straight from the
``MotionLibrary``'s concatenated frame tensors (no interpolation needed, and only the fields
the observation reads for future frames); otherwise ``MotionLibrary.query`` interpolates. Both paths hold the last frame past a
clip's end and report ``at_end`` like ``MotionLibrary.query``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from pgmt import rotations as R


@dataclass
class ReferenceFrame:
    """Reference state at frames ``f`` only (no future frames): an episode's first state."""

    body_pos_w: Tensor  # [N, B, 3] clip frame (no world placement yet)
    body_quat_w: Tensor  # [N, B, 4]
    body_lin_vel_w: Tensor  # [N, B, 3]
    body_ang_vel_w: Tensor  # [N, B, 3]
    joint_pos: Tensor  # [N, J]
    joint_vel: Tensor  # [N, J]
    contacts: Tensor  # [N, 2] bool (left, right foot)


@dataclass
class ReferenceSample(ReferenceFrame):
    """Reference at frames ``f`` (current, ``[N, ...]``) and ``f + 2^k − 1`` (``[N, K, ...]``)."""

    at_end: Tensor  # [N] bool
    fut_joint_pos: Tensor  # [N, K, J]
    fut_joint_vel: Tensor  # [N, K, J]
    fut_root_quat_w: Tensor  # [N, K, 4]
    fut_root_lin_vel_w: Tensor  # [N, K, 3]
    root_rot_w: Tensor  # [N, 3, 3] rotation matrix of the current root (anchor) orientation


class ReferenceReader:
    """Reads ``ReferenceSample``s of a ``MotionLibrary`` for per-env clips and frames."""

    def __init__(self, motions, num_future: int, frames_per_step: float) -> None:
        self.motions = motions
        self.num_future = num_future
        self.integer = abs(frames_per_step - round(frames_per_step)) < 1e-6 and frames_per_step >= 1
        # future frames at t + 2^k - 1 *control steps*, i.e. (2^k - 1) * frames_per_step frames
        offsets = motions.future_offsets(num_future)  # [K] long
        self.offsets = offsets * int(round(frames_per_step)) if self.integer else None
        self.offsets_f = offsets.to(torch.float32) * float(frames_per_step)  # [K]
        self._root_quat = motions.body_quat_w[:, 0].contiguous()  # [F, 4]
        self._root_lin_vel = motions.body_lin_vel_w[:, 0].contiguous()  # [F, 3]
        self._root_rot = R.quat_to_matrix(self._root_quat)  # [F, 3, 3], computed once

    def read_frame(self, clip_ids: Tensor, frames: Tensor) -> ReferenceFrame:
        """The fields of ``read(clip_ids, frames)`` at the current frame that a reset needs
        (same values; skips the future frames and rotation matrix)."""
        m = self.motions
        if not self.integer:
            c = m.query(clip_ids, frames)
            return ReferenceFrame(c.body_pos_w, c.body_quat_w, c.body_lin_vel_w,
                                  c.body_ang_vel_w, c.joint_pos, c.joint_vel,
                                  c.contacts)  # fmt: skip
        last = m.num_frames[clip_ids] - 1
        return self._gather_frame(
            m.offsets[clip_ids] + torch.minimum(frames.long(), last).clamp_min(0)
        )

    def _gather_frame(self, g: Tensor) -> ReferenceFrame:
        """The current-frame fields at global frame indices ``g [N]``."""
        m = self.motions
        sel = torch.index_select  # one gather per field (cheaper per call than tensor indexing)
        return ReferenceFrame(
            body_pos_w=sel(m.body_pos_w, 0, g),
            body_quat_w=sel(m.body_quat_w, 0, g),
            body_lin_vel_w=sel(m.body_lin_vel_w, 0, g),
            body_ang_vel_w=sel(m.body_ang_vel_w, 0, g),
            joint_pos=sel(m.joint_pos, 0, g),
            joint_vel=sel(m.joint_vel, 0, g),
            contacts=sel(m.contacts, 0, g),
        )

    def read(self, clip_ids: Tensor, frames: Tensor) -> ReferenceSample:
        """Sample for ``clip_ids [N]`` at ``frames [N]`` (long on the integer path, else float)."""
        m = self.motions
        if not self.integer:
            cur = m.query(clip_ids, frames)
            n, k = clip_ids.shape[0], self.num_future
            fut_frames = frames.to(torch.float32).unsqueeze(-1) + self.offsets_f  # [N, K]
            ids = clip_ids.unsqueeze(-1).expand(n, k).reshape(-1)
            fut = m.query(ids, fut_frames.reshape(-1)).reshape(n, k)
            return ReferenceSample(
                cur.body_pos_w, cur.body_quat_w, cur.body_lin_vel_w, cur.body_ang_vel_w,
                cur.joint_pos, cur.joint_vel, cur.contacts, cur.at_end,
                fut.joint_pos, fut.joint_vel, fut.root_quat_w, fut.body_lin_vel_w[:, :, 0],
                R.quat_to_matrix(cur.root_quat_w),
            )  # fmt: skip
        last = m.num_frames[clip_ids] - 1  # [N]
        f = frames.long()
        at_end = f >= last
        fk = torch.minimum(f.unsqueeze(-1) + self.offsets, last.unsqueeze(-1)).clamp_min(0)
        g = m.offsets[clip_ids].unsqueeze(-1) + fk  # [N, K] global frame indices
        g0 = g[:, 0]
        gf = g.reshape(-1)
        sel = torch.index_select
        cur = self._gather_frame(g0)
        return ReferenceSample(
            **vars(cur),
            at_end=at_end,
            fut_joint_pos=sel(m.joint_pos, 0, gf).view(*g.shape, -1),
            fut_joint_vel=sel(m.joint_vel, 0, gf).view(*g.shape, -1),
            fut_root_quat_w=sel(self._root_quat, 0, gf).view(*g.shape, 4),
            fut_root_lin_vel_w=sel(self._root_lin_vel, 0, gf).view(*g.shape, 3),
            root_rot_w=sel(self._root_rot, 0, g0),
        )
