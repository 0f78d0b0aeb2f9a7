"""`pgmt.quat_np` (numpy, for the torch-free tools) against `pgmt.rotations` (torch), float64,
and against properties neither implementation defines (norms, inverses, a known rotation)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pgmt import quat_np as Q
from pgmt import rotations as R


def unit(rng, *shape):
    q = rng.normal(size=(*shape, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def t(x):
    return torch.from_numpy(np.asarray(x, dtype=np.float64))


def test_products_rotations_and_logs_match_torch(rng):
    a, b = unit(rng, 64), unit(rng, 64)
    v = rng.normal(size=(64, 3))
    pairs = [
        (Q.quat_mul(a, b), R.quat_mul(t(a), t(b))),
        (Q.quat_conj(a), R.quat_conj(t(a))),
        (Q.quat_apply(a, v), R.quat_apply(t(a), t(v))),
        (Q.quat_apply_inverse(a, v), R.quat_apply_inverse(t(a), t(v))),
        (Q.quat_to_matrix(a), R.quat_to_matrix(t(a))),
        (Q.quat_to_rotvec(a), R.quat_to_rotvec(t(a))),
        (Q.yaw_from_quat(a), R.yaw_from_quat(t(a))),
        (Q.quat_from_yaw(v[:, 0]), R.quat_from_yaw(t(v[:, 0]))),
        (Q.quat_angle_between(a, b), R.quat_angle_between(t(a), t(b))),
        (Q.angular_velocity_world(a, b, 0.02), R.angular_velocity_world(t(a), t(b), 0.02)),
    ]
    for got, want in pairs:
        np.testing.assert_allclose(got, want.numpy(), rtol=1e-12, atol=1e-12)


def test_slerp_and_continuity_match_torch(rng):
    a, b = unit(rng, 50), unit(rng, 50)
    b[:5] = -a[:5]  # the same rotations: the near branch
    s = rng.uniform(size=50)
    np.testing.assert_allclose(Q.quat_slerp(a, b, s), R.quat_slerp(t(a), t(b), t(s)).numpy(),
                               rtol=1e-12, atol=1e-12)  # fmt: skip
    track = unit(rng, 40, 3) * rng.choice([-1.0, 1.0], size=(40, 3, 1))
    np.testing.assert_array_equal(Q.quat_make_continuous(track, axis=0),
                                  R.quat_make_continuous(t(track), dim=0).numpy())  # fmt: skip
    one = track[:1]  # a single frame is continuous as it is (a stream's first frame)
    np.testing.assert_array_equal(Q.quat_make_continuous(one, axis=0), one)


def test_known_values():
    quarter = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])  # 90 deg about z
    np.testing.assert_allclose(Q.quat_apply(quarter, [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-15)
    assert Q.yaw_from_quat(quarter) == pytest.approx(np.pi / 2)
    np.testing.assert_allclose(Q.quat_to_rotvec(quarter), [0.0, 0.0, np.pi / 2], atol=1e-15)
    half = Q.quat_slerp(np.array([1.0, 0, 0, 0]), quarter, 0.5)
    assert Q.yaw_from_quat(half) == pytest.approx(np.pi / 4)
    q = Q.quat_mul(quarter, Q.quat_conj(quarter))
    np.testing.assert_allclose(q, [1.0, 0.0, 0.0, 0.0], atol=1e-15)
    m = Q.quat_to_matrix(quarter)
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-15)
