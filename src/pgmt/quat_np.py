"""Rotation helpers on numpy arrays, for the code that runs without torch (motion processing,
`pgmt.sim2sim`).

The same conventions and formulas as `pgmt.rotations` (``w x y z`` quaternions in the last
axis, broadcasting over leading axes, dtype kept); `tests/test_quat_np.py` holds the two
against each other in float64.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-9


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion ``q / |q|``; ``[..., 4]``."""
    return q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), _EPS)


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion); ``[..., 4]``."""
    return np.concatenate((q[..., :1], -q[..., 1:]), axis=-1)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b``; ``[..., 4]``."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack((
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ), axis=-1)  # fmt: skip


def quat_apply(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors ``v [..., 3]`` rotated by unit quaternions ``q [..., 4]``."""
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_apply_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors ``v [..., 3]`` rotated by the inverse of ``q [..., 4]``."""
    return quat_apply(quat_conj(q), v)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``[..., 3, 3]`` (columns: the rotated axes) of unit ``q [..., 4]``."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    rows = (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Logarithm map: the rotation vector ``[..., 3]`` (angle in [0, π]) of unit ``q``."""
    q = np.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    sin_half = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(sin_half, q[..., :1])
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = angle / np.maximum(sin_half, 1e-12)
    return np.where(sin_half > 1e-7, ratio, 2.0 + sin_half**2 / 3) * v


def quat_slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation along the shorter arc; ``t [...]`` in [0, 1]."""
    t = np.asarray(t)[..., None]
    dot = (q0 * q1).sum(-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    theta = np.arccos(np.minimum(np.abs(dot), 1.0))
    sin_theta = np.sin(theta)
    near = sin_theta < 1e-6
    safe = np.maximum(sin_theta, 1e-12)
    w0 = np.where(near, 1 - t, np.sin((1 - t) * theta) / safe)
    w1 = np.where(near, t, np.sin(t * theta) / safe)
    return quat_normalize(w0 * q0 + w1 * q1)


def quat_make_continuous(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Signs flipped along ``axis`` so that neighbouring quaternions have a dot product ≥ 0."""
    q = np.moveaxis(q, axis, 0)
    dots = (q[1:] * q[:-1]).sum(-1)
    flips = np.cumprod(np.where(dots < 0, -1.0, 1.0).astype(q.dtype), axis=0)
    first = np.ones((1, *q.shape[1:-1]), dtype=flips.dtype)  # (also for a single frame)
    signs = np.concatenate((first, flips), axis=0)[..., None]
    return np.moveaxis(q * signs, 0, axis)


def angular_velocity_world(q0: np.ndarray, q1: np.ndarray, dt: float) -> np.ndarray:
    """World-frame angular velocity (rad/s) taking ``q0`` to ``q1`` in ``dt`` s."""
    return quat_to_rotvec(quat_mul(q1, quat_conj(q0))) / dt


def yaw_from_quat(q: np.ndarray) -> np.ndarray:
    """Heading (rad) of the rotated x axis about world z; ``[...]``."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quat_from_yaw(yaw: np.ndarray) -> np.ndarray:
    """Quaternion ``[..., 4]`` of a rotation by ``yaw [...]`` (rad) about world z."""
    half = 0.5 * np.asarray(yaw)
    zero = np.zeros_like(half)
    return np.stack((np.cos(half), zero, zero, np.sin(half)), axis=-1)


def quat_angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Geodesic angle (rad, in [0, π]) between the rotations ``a`` and ``b``; ``[...]``."""
    return 2.0 * np.arccos(np.minimum(np.abs((a * b).sum(-1)), 1.0))
