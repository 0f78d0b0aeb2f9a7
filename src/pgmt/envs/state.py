"""The robot and reference tensors one control step of the tracking terms reads.

``TrackingState`` bundles raw read-outs (robot from the simulator, reference from the motion
library, already moved into the episode's world placement) and computes the shared derived
quantities once, lazily (`cached_property`, lock-free), so a reward term is a few lines.

Root-centric tracking (decision): the reference bodies are *re-anchored* to the robot: each
reference body's offset from the reference anchor is rotated by the heading difference
``yaw(robot anchor) − yaw(reference anchor)`` and added to the robot anchor's position (all
three axes). Reference body orientations and velocities get the same heading rotation. Body
errors therefore measure posture relative to the anchor, independent of global position and
heading (the BeyondMimic construction, but re-anchoring height too, so body errors do not
change when the whole robot stands higher on a step; the anchor's own height is the
floating-anchor term's job). Tilt is not removed: a leaning robot shows it in every body.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor

from pgmt import rotations as R


class cached_property:  # noqa: N801 (named after the functools decorator it replaces)
    """``functools.cached_property`` without its lock (Python < 3.12 takes an ``RLock`` on
    every first access, which ``torch.compile`` cannot trace): the value is computed on the
    first read and stored in the instance ``__dict__``, which later reads find first."""

    def __init__(self, fn) -> None:
        self.fn = fn
        self.name = fn.__name__
        self.__doc__ = fn.__doc__

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        value = self.fn(obj)
        obj.__dict__[self.name] = value
        return value


def index_or_slice(ids: Tensor) -> slice | Tensor:
    """``ids [M]`` as a basic slice when they are consecutive and ascending (indexing with it
    makes a view, no gather kernel), else ``ids`` itself. Reads ``ids`` on the host: call it
    once, at construction."""
    v = [int(i) for i in ids.tolist()]
    if v and v == list(range(v[0], v[0] + len(v))):
        return slice(v[0], v[0] + len(v))
    return ids


_SLICED_GROUPS = ("upper_bodies", "lower_bodies", "upper_joints", "lower_joints")


@dataclass(frozen=True, eq=False)
class BodyLayout:
    """Index tensors and per-joint constants of the robot, on the env's device.

    Body indices refer to the ``[N, B, ...]`` body axis, joint indices to the ``[N, J]`` axis.
    """

    anchor: int
    """Body index of the root anchor (the pelvis)."""
    upper_bodies: Tensor
    """[Bu] long: upper-body links."""
    lower_bodies: Tensor
    """[Bl] long: lower-body links."""
    upper_joints: Tensor
    """[Ju] long: upper-body joints."""
    lower_joints: Tensor
    """[Jl] long: lower-body joints."""
    feet: Tensor
    """[F] long: foot bodies in the order of the simulator's foot contact forces (left, right)."""
    end_effectors: Tensor
    """[E] long: end-effector bodies (ankles/feet and wrists/hands)."""
    undesired_contact_bodies: Tensor
    """[U] long: bodies that should not touch the ground."""
    impact_bodies: Tensor
    """[I] long: head/torso bodies whose ground contact forces are penalised."""
    joint_limits: Tensor
    """[J, 2] soft joint position limits (rad): lower, upper."""
    default_joint_pos: Tensor
    """[J] default joint positions (rad)."""

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "_sel", {name: index_or_slice(getattr(self, name)) for name in _SLICED_GROUPS}
        )

    def sel(self, group: str) -> slice | Tensor:
        """Index group ``group`` (``upper_bodies``, ``lower_bodies``, ``upper_joints``,
        ``lower_joints``) for indexing a body or joint axis: a slice where the group is
        consecutive (a view), else its index tensor; the same rows either way."""
        return self._sel[group]


@dataclass(eq=False)
class TrackingState:
    """One step's robot and reference read-outs (world frame unless the name says ``_b``/``_h``).

    ``_h`` = the heading frame of the reference anchor (z up, x along the anchor's yaw).
    """

    layout: BodyLayout
    dt: float
    """Control step (s)."""
    # robot
    body_pos_w: Tensor  # [N, B, 3]
    body_quat_w: Tensor  # [N, B, 4]
    body_lin_vel_w: Tensor  # [N, B, 3]
    body_ang_vel_w: Tensor  # [N, B, 3]
    joint_pos: Tensor  # [N, J]
    joint_vel: Tensor  # [N, J]
    # reference (already placed in this episode's world frame)
    ref_body_pos_w: Tensor  # [N, B, 3]
    ref_body_quat_w: Tensor  # [N, B, 4]
    ref_body_lin_vel_w: Tensor  # [N, B, 3]
    ref_body_ang_vel_w: Tensor  # [N, B, 3]
    ref_joint_pos: Tensor  # [N, J]
    ref_joint_vel: Tensor  # [N, J]
    # control
    action: Tensor  # [N, J] policy output this step
    prev_action: Tensor  # [N, J] policy output the step before
    # optional pieces (defaults: flat ground, no contacts data, not recovering)
    ground_height: Tensor | None = None  # [N, B] terrain height under each body origin (m)
    foot_force_w: Tensor | None = None  # [N, F, 3] contact force on each foot (N)
    body_contact_force_w: Tensor | None = None  # [N, B, 3] ground contact force per body (N)
    foot_contact: Tensor | None = None  # [N, F] bool, this step
    prev_foot_contact: Tensor | None = None  # [N, F] bool, previous step
    prev_phase_time: Tensor | None = None  # [N, F] duration (s) of each foot's phase before now
    touchdown_spread: Tensor | None = None  # [N, F] terrain height spread under each foot (m)
    ref_contacts: Tensor | None = None  # [N, F] bool reference foot contacts
    prev_anchor_lin_vel_w: Tensor | None = None  # [N, 3] robot anchor velocity last step
    prev_ee_lin_vel_w: Tensor | None = None  # [N, E, 3] robot end-effector velocity last step
    prev_ref_ee_lin_vel_w: Tensor | None = None  # [N, E, 3] reference ee velocity last step
    corrected_vel_xy_w: Tensor | None = None  # [N, 2] corrected planar anchor velocity target
    relax_shift: dict[str, Tensor] = field(default_factory=dict)  # name -> [N, E] α·χ·τ
    recovering: Tensor | None = None  # [N] bool
    ref_anchor_yaw: Tensor | None = None  # [N] yaw of ref_anchor_quat_w (None: computed from it)

    # ---- anchors -----------------------------------------------------------------------------
    @property
    def num_envs(self) -> int:
        return self.body_pos_w.shape[0]

    @property
    def anchor_pos_w(self) -> Tensor:  # [N, 3]
        return self.body_pos_w[:, self.layout.anchor]

    @property
    def anchor_quat_w(self) -> Tensor:  # [N, 4]
        return self.body_quat_w[:, self.layout.anchor]

    @property
    def ref_anchor_pos_w(self) -> Tensor:  # [N, 3]
        return self.ref_body_pos_w[:, self.layout.anchor]

    @property
    def ref_anchor_quat_w(self) -> Tensor:  # [N, 4]
        return self.ref_body_quat_w[:, self.layout.anchor]

    @cached_property
    def ground(self) -> Tensor:
        """[N, B] terrain height under each body (0 on flat ground)."""
        if self.ground_height is None:
            return torch.zeros_like(self.body_pos_w[..., 2])
        return self.ground_height

    @cached_property
    def heading_delta(self) -> Tensor:
        """[N] yaw (rad) taking the reference anchor's heading to the robot anchor's."""
        ref_yaw = self.ref_anchor_yaw
        if ref_yaw is None:
            ref_yaw = R.yaw_from_quat(self.ref_anchor_quat_w)
        return R.yaw_from_quat(self.anchor_quat_w) - ref_yaw

    @cached_property
    def _heading_cs(self) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        d = self.heading_delta
        return torch.cos(d), torch.sin(d), torch.cos(0.5 * d), torch.sin(0.5 * d)

    def rotate_heading(self, v_w: Tensor) -> Tensor:
        """Turn reference vectors ``v_w [N, ..., 3]`` by the heading difference (about z)."""
        c, s, _, _ = self._heading_cs
        return R.rotate_about_z(v_w, c, s)

    @property
    def heading_delta_quat(self) -> Tensor:
        """[N, 1, 4] the heading difference as a quaternion (yaw about z)."""
        return R.quat_from_yaw(self.heading_delta).unsqueeze(1)

    # ---- re-anchored reference (root-centric) ------------------------------------------------
    @cached_property
    def _ref_turned(self) -> tuple[Tensor, Tensor, Tensor]:
        """Reference body offsets from the reference anchor, linear and angular velocities
        ``[N, B, 3]`` each, turned by the heading difference in one call (element-wise: the
        same values as three calls)."""
        offset = self.ref_body_pos_w - self.ref_anchor_pos_w.unsqueeze(1)
        b = offset.shape[1]
        turned = self.rotate_heading(
            torch.cat((offset, self.ref_body_lin_vel_w, self.ref_body_ang_vel_w), dim=1)
        )
        return turned[:, :b], turned[:, b : 2 * b], turned[:, 2 * b :]

    @cached_property
    def ref_body_pos_anchored_w(self) -> Tensor:
        """[N, B, 3] reference bodies re-anchored to the robot anchor's position and heading."""
        return self.anchor_pos_w.unsqueeze(1) + self._ref_turned[0]

    @cached_property
    def ref_body_quat_anchored_w(self) -> Tensor:
        """[N, B, 4] reference body orientations turned by the heading difference."""
        _, _, ch, sh = self._heading_cs
        return R.quat_mul_yaw(ch, sh, self.ref_body_quat_w)

    @cached_property
    def ref_body_lin_vel_anchored_w(self) -> Tensor:
        """[N, B, 3] reference body linear velocities turned by the heading difference."""
        return self._ref_turned[1]

    @cached_property
    def ref_body_ang_vel_anchored_w(self) -> Tensor:
        """[N, B, 3] reference body angular velocities turned by the heading difference."""
        return self._ref_turned[2]

    @cached_property
    def ee_lin_vel_w(self) -> Tensor:
        """[N, E, 3] linear velocities of the end effectors (m/s)."""
        return torch.index_select(self.body_lin_vel_w, 1, self.layout.end_effectors)

    @cached_property
    def ref_ee_lin_vel_w(self) -> Tensor:
        """[N, E, 3] reference end-effector linear velocities (m/s, not turned)."""
        return torch.index_select(self.ref_body_lin_vel_w, 1, self.layout.end_effectors)

    # ---- per-body errors ---------------------------------------------------------------------
    @cached_property
    def body_pos_err(self) -> Tensor:
        """[N, B] distance (m) of each body from its re-anchored reference."""
        return (self.body_pos_w - self.ref_body_pos_anchored_w).norm(dim=-1)

    @cached_property
    def body_ori_err(self) -> Tensor:
        """[N, B] geodesic angle (rad) between each body and its re-anchored reference."""
        return R.quat_angle_between(self.body_quat_w, self.ref_body_quat_anchored_w)

    @cached_property
    def body_lin_vel_err_sq(self) -> Tensor:
        """[N, B] squared linear velocity error ((m/s)²) per body."""
        return (self.body_lin_vel_w - self.ref_body_lin_vel_anchored_w).square().sum(-1)

    @cached_property
    def body_ang_vel_err_sq(self) -> Tensor:
        """[N, B] squared angular velocity error ((rad/s)²) per body."""
        return (self.body_ang_vel_w - self.ref_body_ang_vel_anchored_w).square().sum(-1)

    @cached_property
    def joint_pos_err(self) -> Tensor:
        """[N, J] absolute joint position error (rad)."""
        return (self.joint_pos - self.ref_joint_pos).abs()

    @cached_property
    def joint_vel_err_sq(self) -> Tensor:
        """[N, J] squared joint velocity error ((rad/s)²)."""
        return (self.joint_vel - self.ref_joint_vel).square()

    @cached_property
    def anchor_height_rel(self) -> Tensor:
        """[N] robot anchor height above the terrain under it (m)."""
        if self.ground_height is None:  # flat ground at 0: z − 0 is z, bit for bit
            return self.anchor_pos_w[:, 2]
        return self.anchor_pos_w[:, 2] - self.ground[:, self.layout.anchor]

    @cached_property
    def anchor_height_err(self) -> Tensor:
        """[N] terrain-relative anchor height minus the reference anchor height (m)."""
        return self.anchor_height_rel - self.ref_anchor_pos_w[:, 2]

    @cached_property
    def body_height_rel(self) -> Tensor:
        """[N, B] height (m) of each body origin above the terrain under it."""
        if self.ground_height is None:  # flat ground at 0: z − 0 is z, bit for bit
            return self.body_pos_w[..., 2]
        return self.body_pos_w[..., 2] - self.ground
