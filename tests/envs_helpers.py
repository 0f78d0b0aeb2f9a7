"""Hand-built tracking states for the pgmt.envs term tests (a 5-body, 4-joint toy robot)."""

from __future__ import annotations

import math

import torch

from pgmt import rotations as R
from pgmt.envs.state import BodyLayout, TrackingState

# bodies: 0 pelvis (anchor), 1 torso (upper), 2 hand (upper, ee), 3 left foot, 4 right foot
# (lower, feet, ee); joints: 0, 1 lower; 2, 3 upper. Undesired contacts and impacts: pelvis and
# torso (hands and feet may touch the ground).


def toy_layout() -> BodyLayout:
    L = lambda *v: torch.tensor(v, dtype=torch.long)  # noqa: E731
    return BodyLayout(
        anchor=0,
        upper_bodies=L(1, 2),
        lower_bodies=L(3, 4),
        upper_joints=L(2, 3),
        lower_joints=L(0, 1),
        feet=L(3, 4),
        end_effectors=L(2, 3, 4),
        undesired_contact_bodies=L(0, 1),
        impact_bodies=L(0, 1),
        joint_limits=torch.tensor([[-1.0, 1.0]] * 4),
        default_joint_pos=torch.tensor([0.1, -0.1, 0.2, 0.0]),
    )


def random_reference(n: int, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    pos = torch.randn(n, 5, 3, generator=g) * 0.3
    pos[:, 0, 2] = 0.8  # pelvis height
    pos[:, 3:, 2] = 0.05  # feet near the ground
    pos[:, 1, 2] = 1.1
    pos[:, 2, 2] = 0.9
    quat = R.quat_normalize(torch.randn(n, 5, 4, generator=g))
    # an upright-ish anchor with some yaw
    yaw = torch.rand(n, generator=g) * 2 * math.pi
    quat[:, 0] = R.quat_from_yaw(yaw)
    lin_vel = torch.randn(n, 5, 3, generator=g)
    lin_vel[:, 3:] = 0.0  # feet planted
    return dict(
        body_pos_w=pos,
        body_quat_w=quat,
        body_lin_vel_w=lin_vel,
        body_ang_vel_w=torch.randn(n, 5, 3, generator=g),
        joint_pos=torch.randn(n, 4, generator=g) * 0.3,
        joint_vel=torch.randn(n, 4, generator=g),
    )


def _feet_only_forces(n: int) -> torch.Tensor:
    """``[n, 5, 3]`` ground forces: 150 N up on each foot, nothing on the other bodies."""
    f = torch.zeros(n, 5, 3)
    f[:, 3:, 2] = 150.0
    return f


def perfect_state(n: int = 3, seed: int = 0, **overrides) -> TrackingState:
    """Robot exactly on its reference, zero actions, feet in contact matching the reference."""
    ref = random_reference(n, seed)
    robot = {k: v.clone() for k, v in ref.items()}
    kw = dict(
        layout=toy_layout(),
        dt=0.02,
        **robot,
        **{f"ref_{k}": v for k, v in ref.items()},
        action=torch.zeros(n, 4),
        prev_action=torch.zeros(n, 4),
        ground_height=torch.zeros(n, 5),
        foot_force_w=torch.tensor([0.0, 0.0, 150.0]).expand(n, 2, 3).clone(),
        body_contact_force_w=_feet_only_forces(n),
        foot_contact=torch.ones(n, 2, dtype=torch.bool),
        prev_foot_contact=torch.ones(n, 2, dtype=torch.bool),
        prev_phase_time=torch.full((n, 2), 0.5),
        touchdown_spread=torch.zeros(n, 2),
        ref_contacts=torch.ones(n, 2, dtype=torch.bool),
        prev_anchor_lin_vel_w=ref["body_lin_vel_w"][:, 0].clone(),
        prev_ee_lin_vel_w=ref["body_lin_vel_w"][:, [2, 3, 4]].clone(),
        prev_ref_ee_lin_vel_w=ref["body_lin_vel_w"][:, [2, 3, 4]].clone(),
        corrected_vel_xy_w=ref["body_lin_vel_w"][:, 0, :2].clone(),
        recovering=torch.zeros(n, dtype=torch.bool),
    )
    kw.update(overrides)
    return TrackingState(**kw)


def with_robot(state: TrackingState, **robot) -> TrackingState:
    """A copy of ``state`` with some robot tensors replaced (cached derived values dropped)."""
    fields = {k: v for k, v in state.__dict__.items() if k in TrackingState.__dataclass_fields__}
    fields.update(robot)
    return TrackingState(**fields)
