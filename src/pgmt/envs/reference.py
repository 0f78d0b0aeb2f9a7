"""Reference sources: what the env tracks, read per control step as the current frame's full
state plus K future frames at t + 2^k − 1 control steps.

A source answers `ReferenceSource`'s two reads for per-env (clip, frame) pairs. `ClipSource`
reads clips of a ``MotionLibrary`` (training and evaluation); `StreamSource` reads a live
timeline that a caller appends frames to (teleoperation), and so sees only as far ahead as the
frames it holds: a future frame past the newest one received is filled by holding the newest
(the rule a clip follows past its last frame), and `StreamSource.lookahead` says how far it saw.

`ClipSource`: when the motion rate is an integer multiple of the control rate (the default: both
50 Hz), frames are gathered straight from the library's concatenated frame tensors (only the
fields the observation reads for future frames); otherwise ``MotionLibrary.query`` interpolates.
Both paths hold the last frame past a clip's end and report ``at_end`` like
``MotionLibrary.query``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import torch
from torch import Tensor

from pgmt import rotations as R
from pgmt.envs.relaxation import rotate_xy_cs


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
    root_yaw: Tensor  # [N] heading ψ (rad) of the current root
    root_inv_heading_cs: Tensor  # [N, 2] cos(−ψ), sin(−ψ) of the current root
    fut_root_lin_vel_h: Tensor  # [N, K, 2] planar root velocity in each frame's own heading frame


def heading_fields(root_quat_w: Tensor, root_lin_vel_w: Tensor) -> tuple[Tensor, ...]:
    """Per-frame heading quantities of root orientations ``[..., 4]`` and velocities ``[..., 3]``:
    ψ ``[...]``, cos(−ψ) and sin(−ψ) ``[...]`` and the planar velocity in the heading frame
    ``[..., 2]`` (element-wise: a frame's values do not depend on which other frames are
    computed with it, so they can be tabulated once)."""
    yaw = R.yaw_from_quat(root_quat_w)
    c_inv, s_inv = torch.cos(-yaw), torch.sin(-yaw)
    return yaw, c_inv, s_inv, rotate_xy_cs(root_lin_vel_w[..., :2], c_inv, s_inv)


@runtime_checkable
class ReferenceSource(Protocol):
    """Where the env's reference comes from (`TrackingEnv`'s ``reference`` argument)."""

    num_future: int
    """K, the future frames of every `read`"""
    integer: bool
    """frames are long indices (a whole number of source frames per control step), else float"""
    sees_future: bool
    """every future frame is the source's own (a stream's past its newest frame are filled)"""
    frames_per_step: float
    """source frames per control step"""

    def read(self, clip_ids: Tensor, frames: Tensor) -> ReferenceSample:
        """The reference of envs at ``clip_ids [N]``, ``frames [N]``, with its future frames."""
        ...

    def read_frame(self, clip_ids: Tensor, frames: Tensor) -> ReferenceFrame:
        """The current-frame fields of `read` (an episode's first state)."""
        ...


def check_source(source: ReferenceSource, num_future: int, frames_per_step: float) -> None:
    """Raise unless ``source`` is a `ReferenceSource` of ``num_future`` future frames that
    advances ``frames_per_step`` frames a control step."""
    if not isinstance(source, ReferenceSource):
        raise TypeError(f"{type(source).__name__} is no ReferenceSource (pgmt.envs.reference)")
    if source.num_future != num_future:
        raise ValueError(f"the reference source reads {source.num_future} future frames; the env "
                         f"observes {num_future} (EnvConfig.num_future)")  # fmt: skip
    if abs(source.frames_per_step - frames_per_step) > 1e-6:
        raise ValueError(
            f"the reference source advances {source.frames_per_step:g} frames a control step; "
            f"the env's motion library {frames_per_step:g}: give the library the control rate"
        )


class ClipSource:
    """Reads ``ReferenceSample``s of a ``MotionLibrary`` for per-env clips and frames."""

    sees_future = True

    def __init__(self, motions, num_future: int, frames_per_step: float) -> None:
        self.motions = motions
        self.num_future = num_future
        self.frames_per_step = float(frames_per_step)
        self.integer = abs(frames_per_step - round(frames_per_step)) < 1e-6 and frames_per_step >= 1
        # future frames at t + 2^k - 1 *control steps*, i.e. (2^k - 1) * frames_per_step frames
        offsets = motions.future_offsets(num_future)  # [K] long; offsets[0] = 0: frame t
        self.offsets = offsets * int(round(frames_per_step)) if self.integer else None
        self.offsets_f = offsets.to(torch.float32) * float(frames_per_step)  # [K]
        root_quat = motions.body_quat_w[:, 0]  # [F, 4]
        root_lin_vel = motions.body_lin_vel_w[:, 0]  # [F, 3]
        yaw, c_inv, s_inv, vel_h = heading_fields(root_quat, root_lin_vel)
        # per-frame root tables, computed once, one gather each per step: the current frame's
        # [F, 12] (rotation matrix 9, ψ, cos(−ψ), sin(−ψ)) and the future frames' [F, 9]
        # (quaternion 4, linear velocity 3, heading-frame velocity 2)
        self._root_now = torch.cat(
            (R.quat_to_matrix(root_quat).flatten(-2), torch.stack((yaw, c_inv, s_inv), -1)), -1
        )
        self._root_fut = torch.cat((root_quat, root_lin_vel, vel_h), -1)

    def read_frame(self, clip_ids: Tensor, frames: Tensor) -> ReferenceFrame:
        """The fields of ``read(clip_ids, frames)`` at the current frame that a reset needs
        (same values; skips the future frames and rotation matrix)."""
        m = self.motions
        if not self.integer:
            c = m.query(clip_ids, frames)
            return ReferenceFrame(c.body_pos_w, c.body_quat_w, c.body_lin_vel_w,
                                  c.body_ang_vel_w, c.joint_pos, c.joint_vel,
                                  c.contacts)  # fmt: skip
        last = torch.index_select(m.num_frames, 0, clip_ids) - 1
        return self._gather_frame(
            torch.index_select(m.offsets, 0, clip_ids)
            + torch.minimum(frames.long(), last).clamp_min(0)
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
            fut_vel = fut.body_lin_vel_w[:, :, 0]
            yaw, c_inv, s_inv, vel_h = heading_fields(fut.root_quat_w, fut_vel)
            return ReferenceSample(
                cur.body_pos_w, cur.body_quat_w, cur.body_lin_vel_w, cur.body_ang_vel_w,
                cur.joint_pos, cur.joint_vel, cur.contacts, cur.at_end,
                fut.joint_pos, fut.joint_vel, fut.root_quat_w, fut_vel,
                R.quat_to_matrix(cur.root_quat_w), yaw[:, 0],
                torch.stack((c_inv[:, 0], s_inv[:, 0]), -1), vel_h,
            )  # fmt: skip
        last = torch.index_select(m.num_frames, 0, clip_ids) - 1  # [N]
        f = frames.long()
        at_end = f >= last
        fk = torch.minimum(f.unsqueeze(-1) + self.offsets, last.unsqueeze(-1)).clamp_min(0)
        g = torch.index_select(m.offsets, 0, clip_ids).unsqueeze(-1) + fk  # [N, K] global frames
        g0 = g[:, 0]
        gf = g.reshape(-1)
        sel = torch.index_select
        now = sel(self._root_now, 0, g0)  # [N, 14]
        fut = sel(self._root_fut, 0, gf).view(*g.shape, 9)  # [N, K, 9]
        fut_joint_pos = sel(m.joint_pos, 0, gf).view(*g.shape, -1)
        fut_joint_vel = sel(m.joint_vel, 0, gf).view(*g.shape, -1)
        return ReferenceSample(
            body_pos_w=sel(m.body_pos_w, 0, g0),
            body_quat_w=sel(m.body_quat_w, 0, g0),
            body_lin_vel_w=sel(m.body_lin_vel_w, 0, g0),
            body_ang_vel_w=sel(m.body_ang_vel_w, 0, g0),
            joint_pos=fut_joint_pos[:, 0],  # future frame 0 (offset 0) is the current frame
            joint_vel=fut_joint_vel[:, 0],
            contacts=sel(m.contacts, 0, g0),
            at_end=at_end,
            fut_joint_pos=fut_joint_pos,
            fut_joint_vel=fut_joint_vel,
            fut_root_quat_w=fut[..., 0:4],
            fut_root_lin_vel_w=fut[..., 4:7],
            root_rot_w=now[:, 0:9].unflatten(-1, (3, 3)),
            root_yaw=now[:, 9],
            root_inv_heading_cs=now[:, 10:12],
            fut_root_lin_vel_h=fut[..., 7:9],
        )


class StreamSource:
    """A live reference (a teleoperation stream): frames appended as they arrive, one per
    control step, read by frame index.

    Frame ``f`` is the ``f``-th frame appended since `clear`, whatever the env's clip ids (the
    env runs its episode from frame 0). A read of a frame not received yet holds the newest
    one: the current frame when the stream runs late, and every future frame beyond the newest
    (so a stream buffered ``D`` frames ahead shows the policy its true future up to offset
    ``D``, and the newest frame held past it, as a clip shows its last frame past its end).
    ``at_end`` is set once the stream is `close`\\ d and the read reaches its newest frame.
    The last ``capacity`` frames are kept.
    """

    sees_future = False
    integer = True
    frames_per_step = 1.0

    def __init__(
        self,
        num_future: int,
        num_bodies: int,
        num_joints: int,
        capacity: int = 256,
        device: torch.device | str = "cpu",
    ) -> None:
        from pgmt.motion.library import future_offsets

        self.num_future = num_future
        self.offsets = future_offsets(num_future, device)  # [K] frames = control steps
        if capacity <= int(self.offsets[-1]):
            raise ValueError(f"capacity={capacity}: keep more frames than the farthest future "
                             f"offset, {int(self.offsets[-1])}")  # fmt: skip
        self.capacity = capacity
        self.device = torch.device(device)
        f32 = dict(dtype=torch.float32, device=self.device)
        c, b, j = capacity, num_bodies, num_joints
        self._buf = ReferenceFrame(
            body_pos_w=torch.zeros(c, b, 3, **f32), body_quat_w=torch.zeros(c, b, 4, **f32),
            body_lin_vel_w=torch.zeros(c, b, 3, **f32), body_ang_vel_w=torch.zeros(c, b, 3, **f32),
            joint_pos=torch.zeros(c, j, **f32), joint_vel=torch.zeros(c, j, **f32),
            contacts=torch.zeros(c, 2, dtype=torch.bool, device=self.device),
        )  # fmt: skip
        self.clear()

    def clear(self) -> None:
        """Forget every frame (a new stream: its next frame is frame 0)."""
        self.count = 0
        self.closed = False

    @property
    def newest(self) -> int:
        """The index of the newest frame received (−1 before the first)."""
        return self.count - 1

    def append(self, frames: ReferenceFrame) -> None:
        """Add processed frames (every field ``[T, ...]``, oldest first) after the newest."""
        if self.closed:
            raise RuntimeError("the stream was closed: clear() it to start a new one")
        t = frames.joint_pos.shape[0]
        slots = (self.count + torch.arange(t, device=self.device)) % self.capacity
        for name in ReferenceFrame.__dataclass_fields__:
            getattr(self._buf, name)[slots] = getattr(frames, name).to(self.device)
        self.count += t

    def close(self) -> None:
        """No frame follows the newest: reads that reach it report ``at_end``."""
        self.closed = True

    def lookahead(self, frames: Tensor) -> Tensor:
        """``[N]`` frames received beyond ``frames`` (0 when it runs late)."""
        return (self.newest - frames.long()).clamp_min(0)

    def _indices(self, frames: Tensor) -> Tensor:
        if self.count == 0:
            raise RuntimeError("the stream holds no frame yet: append() one before reading")
        oldest = max(self.newest - self.capacity + 1, 0)
        return frames.long().to(self.device).clamp(oldest, self.newest)

    def _gather(self, f: Tensor) -> ReferenceFrame:
        slots = f % self.capacity
        return ReferenceFrame(**{name: getattr(self._buf, name)[slots]
                                 for name in ReferenceFrame.__dataclass_fields__})  # fmt: skip

    def read_frame(self, clip_ids: Tensor, frames: Tensor) -> ReferenceFrame:
        return self._gather(self._indices(frames))

    def read(self, clip_ids: Tensor, frames: Tensor) -> ReferenceSample:
        f = self._indices(frames)  # [N]
        fk = (f.unsqueeze(-1) + self.offsets).clamp_max(self.newest)  # [N, K]
        cur, fut = self._gather(f), self._gather(fk)
        root_quat, root_vel = fut.body_quat_w[..., 0, :], fut.body_lin_vel_w[..., 0, :]
        yaw, c_inv, s_inv, vel_h = heading_fields(root_quat, root_vel)
        at_end = torch.full_like(f, self.closed, dtype=torch.bool) & (frames.long() >= self.newest)
        return ReferenceSample(
            cur.body_pos_w, cur.body_quat_w, cur.body_lin_vel_w, cur.body_ang_vel_w,
            cur.joint_pos, cur.joint_vel, cur.contacts, at_end,
            fut.joint_pos, fut.joint_vel, root_quat, root_vel,
            R.quat_to_matrix(cur.body_quat_w[:, 0]), yaw[:, 0],
            torch.stack((c_inv[:, 0], s_inv[:, 0]), -1), vel_h,
        )  # fmt: skip
