"""Observation layouts (pinned slices) and the functions that fill them.

``("obs","proprio") [N, 96]`` — o_t, five parts:

===============  =========  ===============================================================
slice            part       definition
===============  =========  ===============================================================
``[0:6]``        anchor_ori first two columns of R_robot^T R_ref (robot and reference anchor
                            world rotations): (R00, R10, R20, R01, R11, R21); identity when
                            the robot anchor's orientation equals the reference's
``[6:9]``        ang_vel    pelvis angular velocity in the pelvis frame (rad/s), the gyro
``[9:38]``       joint_pos  q − q_default (rad), joint order of ``pgmt.robot.JOINT_NAMES``
``[38:67]``      joint_vel  q̇ (rad/s)
``[67:96]``      prev_action the policy's previous action (raw network output)
===============  =========  ===============================================================

``("obs","reference") [N, K, 61]`` — frame k at τ = t + 2^k − 1 (control steps):
``[0:29]`` q_ref − q_default (rad), ``[29:58]`` q̇_ref (rad/s), ``[58:61]`` corrected planar
anchor velocity (ṽx, ṽy, 0) in frame τ's reference-anchor heading frame (m/s).

``("obs","history") [N, 10, 96]`` — the ten o frames *before* o_t, oldest first; at an
episode start every slot holds the first o frame.

``("obs","privileged") [N, P]`` — critic-only, noise-free; see ``privileged_layout``.
"""

from __future__ import annotations

import torch
from torch import Tensor

from pgmt import rotations as R
from pgmt.envs.state import TrackingState

PROPRIO_SLICES: dict[str, slice] = {
    "anchor_ori": slice(0, 6),
    "ang_vel": slice(6, 9),
    "joint_pos": slice(9, 38),
    "joint_vel": slice(38, 67),
    "prev_action": slice(67, 96),
}
PROPRIO_DIM = max(s.stop for s in PROPRIO_SLICES.values())
REFERENCE_SLICES: dict[str, slice] = {
    "joint_pos": slice(0, 29),
    "joint_vel": slice(29, 58),
    "corrected_vel": slice(58, 61),
}
REFERENCE_DIM = max(s.stop for s in REFERENCE_SLICES.values())


def observation_shapes(
    history_len: int, num_future: int, priv_dim: int, map_size: int | None = None
) -> dict[str, tuple[int, ...]]:
    """Per-env shapes of the ``("obs", name)`` entries (the env's specs and what an exported
    policy reads): ``elevation [S, S]`` only with a ``map_size`` S (stage 2)."""
    shapes = {
        "proprio": (PROPRIO_DIM,),
        "history": (history_len, PROPRIO_DIM),
        "reference": (num_future, REFERENCE_DIM),
        "privileged": (priv_dim,),
    }
    if map_size is not None:
        shapes["elevation"] = (map_size, map_size)
    return shapes


def anchor_ori_6d(anchor_quat_w: Tensor, ref_anchor_quat_w: Tensor) -> Tensor:
    """First two columns of R_robot^T R_ref, flattened ``[..., 6]`` (see module table)."""
    return R.matrix_first_two_columns(R.quat_mul(R.quat_conj(anchor_quat_w), ref_anchor_quat_w))


def anchor_ori_6d_from_matrices(rot_robot: Tensor, rot_ref: Tensor) -> Tensor:
    """``anchor_ori_6d`` from rotation matrices ``[N, 3, 3]`` (element-wise products, no matmul,
    so each env's value is independent of the batch size)."""
    m = (rot_robot.unsqueeze(-1) * rot_ref[:, :, None, :2]).sum(1)  # [N, 3, 2]
    return m.transpose(-1, -2).reshape(-1, 6)  # columns 0 then 1


def proprio(**parts: Tensor) -> Tensor:
    """o_t ``[N, 96]`` from its parts by name (`PROPRIO_SLICES`: ``anchor_ori [N, 6]``,
    ``ang_vel [N, 3]``, ``joint_pos [N, 29]`` (relative to the default pose), ``joint_vel``,
    ``prev_action``), placed in the table's order."""
    if parts.keys() != PROPRIO_SLICES.keys():
        raise ValueError(f"proprio parts {sorted(parts)}; the layout has {list(PROPRIO_SLICES)}")
    for name, sl in PROPRIO_SLICES.items():
        if parts[name].shape[-1] != sl.stop - sl.start:
            raise ValueError(f"proprio part {name!r} has {parts[name].shape[-1]} values; its "
                             f"slice {sl.start}:{sl.stop} holds {sl.stop - sl.start}")  # fmt: skip
    return torch.cat([parts[name] for name in PROPRIO_SLICES], dim=-1)


MEASURED = slice(0, PROPRIO_SLICES["prev_action"].start)
"""the parts of o_t read from the robot's sensors (noise and encoder bias apply to them); the
previous action is the policy's own output"""
MEASURED_PARTS = tuple(n for n, s in PROPRIO_SLICES.items() if s.stop <= MEASURED.stop)


def measured_part_vector(per_part: dict[str, float]) -> Tensor:
    """``[67]`` over `MEASURED`: each named part filled with its value, 0 elsewhere
    (per-element scales of the observation noise, say)."""
    out = torch.zeros(MEASURED.stop)
    for part, value in per_part.items():
        if part not in MEASURED_PARTS:
            raise ValueError(f"{part!r} is no measured part of the proprioception: "
                             f"{list(MEASURED_PARTS)}")  # fmt: skip
        out[PROPRIO_SLICES[part]] = value
    return out


def on_measured_part(part: str, values: Tensor) -> Tensor:
    """``values [M, width of part]`` placed on ``part`` of a ``[M, 67]`` (`MEASURED`) zero
    vector."""
    sl = PROPRIO_SLICES[part]
    return torch.nn.functional.pad(values, (sl.start, MEASURED.stop - sl.stop))


def reference_frames(
    ref_joint_pos_rel: Tensor, ref_joint_vel: Tensor, corrected_vel_xy_h: Tensor
) -> Tensor:
    """C_t^K ``[N, K, 61]`` from ``[N, K, 29]``, ``[N, K, 29]`` and ``[N, K, 2]`` (heading frame)."""
    zero = torch.zeros_like(corrected_vel_xy_h[..., :1])
    out = torch.cat((ref_joint_pos_rel, ref_joint_vel, corrected_vel_xy_h, zero), dim=-1)
    if out.shape[-1] != REFERENCE_DIM:
        raise ValueError(f"reference parts sum to {out.shape[-1]} values, expected {REFERENCE_DIM}")
    return out


class HistoryBuffer:
    """The last ``length`` frames ``[N, L, D]`` (oldest first) of a per-step vector."""

    def __init__(self, num_envs: int, length: int, dim: int, device: torch.device | str) -> None:
        self.buf = torch.zeros(num_envs, length, dim, device=device)

    def push(self, frame: Tensor) -> None:
        """Append ``frame [N, D]`` as the newest entry, dropping the oldest."""
        self.buf.copy_(torch.cat((self.buf[:, 1:], frame.unsqueeze(1)), dim=1))

    def fill_ids(self, env_ids: Tensor, frame: Tensor) -> None:
        """Envs ``env_ids [M]`` get every slot equal to their row of ``frame [N, D]``."""
        self.buf[env_ids] = frame[env_ids].unsqueeze(1)

    def fill(self, mask: Tensor, frame: Tensor) -> None:
        """Envs where ``mask [N]`` is set get every slot equal to ``frame [N, D]``."""
        self.buf.copy_(torch.where(mask[:, None, None], frame.unsqueeze(1), self.buf))


def privileged_layout(num_bodies: int, num_joints: int = 29, num_families: int = 5) -> dict:
    """Slices of the privileged vector; sizes depend on the body count B."""
    parts = [
        ("anchor_lin_vel_b", 3),  # robot anchor linear velocity, anchor frame (m/s)
        ("anchor_ang_vel_b", 3),  # anchor angular velocity, anchor frame (rad/s)
        ("gravity_b", 3),  # unit gravity in the anchor frame
        ("anchor_ori", 6),  # noise-free anchor_ori_6d
        ("anchor_height", 1),  # terrain-relative anchor height − reference height (m)
        ("anchor_pos_err_h", 2),  # planar position error, reference heading frame (m)
        ("joint_pos", num_joints),  # q − q_default (rad), noise- and bias-free
        ("joint_vel", num_joints),  # q̇ (rad/s)
        ("body_pos_b", 3 * num_bodies),  # bodies in the robot anchor frame (m)
        ("body_pos_err_b", 3 * num_bodies),  # re-anchored reference − robot, anchor frame (m)
        ("body_ori_err", 3 * num_bodies),  # 2 sin(θ/2) axis, robot -> reference, per body
        ("foot_contact", 2),
        ("ref_contact", 2),
        ("terrain_family", num_families),  # one-hot
        ("terrain_level", 1),  # level / 9
        ("recovering", 1),
        ("friction", 1),
    ]
    out, start = {}, 0
    for name, n in parts:
        out[name] = slice(start, start + n)
        start += n
    out["dim"] = start
    return out


def _rotate_inverse_rows(v_w: Tensor, rot: Tensor) -> Tensor:
    """``R^T v`` for ``v_w [N, M, 3]`` and ``rot [N, 3, 3]`` -> ``[N, M, 3]``, element-wise.

    Bit-identical to ``(v_w.unsqueeze(-1) * rot.unsqueeze(1)).sum(-2)`` (same products, summed
    in the same order from +0) without the ``[N, M, 3, 3]`` temporary and its strided reduction.
    """
    r = rot.unsqueeze(1)  # [N, 1, 3, 3]
    out = (v_w[..., 0:1] * r[:, :, 0]).add_(0.0)  # 0 + p0: -0.0 becomes +0.0, as in sum()
    out.add_(v_w[..., 1:2] * r[:, :, 1])
    return out.add_(v_w[..., 2:3] * r[:, :, 2])


def privileged(
    state: TrackingState,
    rot: Tensor,
    anchor_ori: Tensor,
    foot_contact: Tensor,
    episode_block: Tensor,
    anchor_pos_err_h: Tensor,
) -> Tensor:
    """The critic's privileged vector ``[N, P]`` in ``privileged_layout`` order.

    ``rot [N, 3, 3]`` the robot anchor's rotation matrix; ``anchor_ori [N, 6]`` the
    noise-free ``anchor_ori_6d``; ``episode_block [N, F + 3]`` the
    per-episode tail (terrain one-hot, level / 9, recovering, friction; see ``episode_block``).
    ``body_ori_err`` is 2·sin(θ/2)·axis of each body's rotation to its reference (the rotation
    vector to first order, monotonic in θ, cheaper than the logarithm).
    """
    n, b = state.body_pos_w.shape[:2]
    rel = state.body_pos_w - state.anchor_pos_w.unsqueeze(1)  # [N, B, 3]
    err = state.ref_body_pos_anchored_w - state.body_pos_w
    vel = torch.stack(
        (
            state.body_lin_vel_w[:, state.layout.anchor],
            state.body_ang_vel_w[:, state.layout.anchor],
        ),
        dim=1,
    )  # [N, 2, 3]
    v_w = torch.cat((rel, err, vel), dim=1)  # [N, 2B + 2, 3]
    v_b = _rotate_inverse_rows(v_w, rot)  # R^T v
    dq = R.quat_conj_mul(state.body_quat_w, state.ref_body_quat_anchored_w)  # [N, B, 4]
    # 2·(vector part) of the w >= 0 representative: ±2 per body, one multiply
    ori_err = dq[..., 1:] * torch.where(dq[..., :1] < 0, -2.0, 2.0)
    dt = v_b.dtype
    parts = (
        v_b[:, 2 * b :].reshape(n, 6),  # anchor lin vel b, ang vel b
        -rot[:, 2, :],  # gravity (0, 0, -1) in the anchor frame
        anchor_ori,
        state.anchor_height_err.unsqueeze(-1),
        anchor_pos_err_h,
        state.joint_pos - state.layout.default_joint_pos,
        state.joint_vel,
        v_b[:, :b].reshape(n, -1),
        v_b[:, b : 2 * b].reshape(n, -1),
        ori_err.reshape(n, -1),
        foot_contact.to(dt),
        state.ref_contacts.to(dt),
        episode_block,
    )
    return torch.cat(parts, dim=-1)


def episode_block(
    family_onehot: Tensor, level: Tensor, recovering: Tensor, friction: Tensor
) -> Tensor:
    """The per-episode tail of the privileged vector ``[N, F + 3]``: one-hot family, level / 9,
    recovering flag, friction coefficient."""
    dt = friction.dtype
    return torch.cat(
        (family_onehot.to(dt), (level.to(dt) / 9.0).unsqueeze(-1), recovering.to(dt).unsqueeze(-1),
         friction.unsqueeze(-1)), dim=-1,
    )  # fmt: skip
