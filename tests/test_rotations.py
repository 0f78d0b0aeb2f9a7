"""Rotation helpers checked against C MuJoCo's own quaternion routines (float64)."""

import mujoco
import numpy as np
import pytest
import torch

from pgmt import rotations as R

RNG = np.random.default_rng(0)


def _random_quats(n: int) -> np.ndarray:
    q = RNG.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _t(x: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(x, dtype=torch.float64)


def test_mul_apply_matrix_match_mujoco():
    qa, qb = _random_quats(20), _random_quats(20)
    v = RNG.normal(size=(20, 3))
    mul = R.quat_mul(_t(qa), _t(qb)).numpy()
    rot = R.quat_apply(_t(qa), _t(v)).numpy()
    mat = R.quat_to_matrix(_t(qa)).numpy()
    for i in range(20):
        ref = np.zeros(4)
        mujoco.mju_mulQuat(ref, qa[i], qb[i])
        np.testing.assert_allclose(mul[i], ref, atol=1e-12)
        ref_v = np.zeros(3)
        mujoco.mju_rotVecQuat(ref_v, v[i], qa[i])
        np.testing.assert_allclose(rot[i], ref_v, atol=1e-12)
        ref_m = np.zeros(9)
        mujoco.mju_quat2Mat(ref_m, qa[i])
        np.testing.assert_allclose(mat[i], ref_m.reshape(3, 3), atol=1e-12)
    np.testing.assert_allclose(
        R.quat_apply_inverse(_t(qa), R.quat_apply(_t(qa), _t(v))).numpy(), v, atol=1e-12
    )


def test_matrix_roundtrip_and_canonical():
    q = R.quat_canonical(_t(_random_quats(200)))
    back = R.matrix_to_quat(R.quat_to_matrix(q))
    np.testing.assert_allclose(back.numpy(), q.numpy(), atol=1e-10)
    # near-180-degree rotations take the other branches of the conversion
    q180 = _t(np.array([[0.0, 1, 0, 0], [0.0, 0, 1, 0], [0.0, 0, 0, 1], [1e-8, 0.6, 0.8, 0]]))
    q180 = R.quat_normalize(q180)
    back = R.matrix_to_quat(R.quat_to_matrix(q180))
    assert torch.allclose(
        R.quat_angle_between(back, q180), torch.zeros(4, dtype=torch.float64), atol=1e-6
    )


def test_rotvec_roundtrip_matches_mujoco_subquat():
    qa, qb = _random_quats(20), _random_quats(20)
    rel = R.quat_to_rotvec(R.quat_mul(R.quat_conj(_t(qb)), _t(qa))).numpy()
    for i in range(20):
        ref = np.zeros(3)
        mujoco.mju_subQuat(ref, qa[i], qb[i])  # body-frame difference qb^-1 qa as a rotation vector
        np.testing.assert_allclose(rel[i], ref, atol=1e-9)
    rv = _t(RNG.normal(size=(50, 3)))
    rv = rv / rv.norm(dim=-1, keepdim=True) * torch.rand(50, 1, dtype=torch.float64) * 3.1
    np.testing.assert_allclose(
        R.quat_to_rotvec(R.quat_from_rotvec(rv)).numpy(), rv.numpy(), atol=1e-9
    )
    tiny = _t(np.array([[1e-9, 0, 0]]))
    np.testing.assert_allclose(
        R.quat_to_rotvec(R.quat_from_rotvec(tiny)).numpy(), tiny.numpy(), atol=1e-15
    )


def test_yaw_and_slerp():
    yaw = _t(np.array([0.3, -2.0, 3.0]))
    np.testing.assert_allclose(
        R.yaw_from_quat(R.quat_from_yaw(yaw)).numpy(), yaw.numpy(), atol=1e-12
    )
    # yaw is unchanged by a pitch applied in the body frame
    pitch = R.quat_from_axis_angle(_t(np.array([0.0, 1, 0])), _t(np.array(0.4)))
    tilted = R.quat_mul(R.quat_from_yaw(yaw), pitch)
    np.testing.assert_allclose(R.yaw_from_quat(tilted).numpy(), yaw.numpy(), atol=1e-12)
    q0 = R.quat_from_yaw(_t(np.array(0.0)))
    q1 = R.quat_from_yaw(_t(np.array(1.0)))
    mid = R.quat_slerp(q0, -q1, _t(np.array(0.25)))  # sign of q1 must not matter
    assert R.yaw_from_quat(mid).item() == pytest.approx(0.25, abs=1e-12)


def test_continuity_and_angular_velocity():
    yaw = torch.linspace(0, 6.0, 61, dtype=torch.float64)
    q = R.quat_from_yaw(yaw)
    flipped = q.clone()
    flipped[10:20] *= -1
    fixed = R.quat_make_continuous(flipped)
    assert ((fixed[1:] * fixed[:-1]).sum(-1) > 0).all()
    assert torch.allclose(fixed.abs(), q.abs())
    w = R.angular_velocity_world(q[:-1], q[1:], dt=0.1)
    np.testing.assert_allclose(w.numpy(), np.tile([0.0, 0.0, 1.0], (60, 1)), atol=1e-9)


def test_first_two_columns_of_identity():
    six = R.matrix_first_two_columns(_t(np.array([1.0, 0, 0, 0])))
    np.testing.assert_allclose(six.numpy(), [1, 0, 0, 0, 1, 0])


def test_yaw_shortcuts_match_quaternion_algebra_and_mujoco():
    q = _t(_random_quats(12)).reshape(3, 4, 4)
    v = _t(RNG.normal(size=(3, 4, 3)))
    yaw = _t(RNG.uniform(-3, 3, size=3))  # one angle per row, broadcast over 4
    qz = R.quat_from_yaw(yaw)[:, None].expand(3, 4, 4)
    got_v = R.rotate_about_z(v, torch.cos(yaw), torch.sin(yaw))
    got_q = R.quat_mul_yaw(torch.cos(yaw / 2), torch.sin(yaw / 2), q)
    for i in range(3):
        for j in range(4):
            ref_v = np.zeros(3)
            mujoco.mju_rotVecQuat(ref_v, v[i, j].numpy(), qz[i, j].numpy())
            np.testing.assert_allclose(got_v[i, j].numpy(), ref_v, atol=1e-12)
            ref_q = np.zeros(4)
            mujoco.mju_mulQuat(ref_q, qz[i, j].numpy(), q[i, j].numpy())
            np.testing.assert_allclose(got_q[i, j].numpy(), ref_q, atol=1e-12)
