"""Rotation helpers on batched torch tensors.

Quaternions are ``w x y z`` (MuJoCo's order) in the last dimension; every function broadcasts
over leading dimensions and keeps the input dtype, so float64 checks use the same code.
"""

from __future__ import annotations

import torch
from torch import Tensor

from pgmt.memo import device_constant

_EPS = 1e-9


def quat_normalize(q: Tensor) -> Tensor:
    """Unit quaternion ``q / |q|``; shape ``[..., 4]``."""
    return q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)


def quat_conj(q: Tensor) -> Tensor:
    """Conjugate (the inverse of a unit quaternion); shape ``[..., 4]``."""
    return torch.cat([q[..., :1], -q[..., 1:]], dim=-1)


# Hamilton product a ⊗ b as Σ_m a_m · (signed permutation m of b), summed m = 0..3 in order:
# component k of term m is a_m · sign · b_j with (j, sign) = _MUL_TERMS[m][k]. These are the terms of the
# written-out formula (w = aw*bw - ax*bx - ay*by - az*bz, ...) in its order, so the result is
# bit-identical to it (a - p == a + (-p) in IEEE arithmetic) in ~8 kernels instead of ~30.
_MUL_TERMS = (  # per term m: (j, sign) of components w, x, y, z
    ((0, 1), (1, 1), (2, 1), (3, 1)),  # aw * ( bw,  bx,  by,  bz)
    ((1, -1), (0, 1), (3, -1), (2, 1)),  # ax * (-bx,  bw, -bz,  by)
    ((2, -1), (3, 1), (0, 1), (1, -1)),  # ay * (-by,  bz,  bw, -bx)
    ((3, -1), (2, -1), (1, 1), (0, 1)),  # az * (-bz, -by,  bx,  bw)
)
# quat_to_matrix: entry e = 2·(p[a] + sign·p[b]) of the products q_i q_j (1 − that on the diagonal)
_MAT_TERMS = (
    (10, 15, 1), (6, 3, -1), (7, 2, 1),  # 1-2(yy+zz), 2(xy-wz), 2(xz+wy)
    (6, 3, 1), (5, 15, 1), (11, 1, -1),  # 2(xy+wz), 1-2(xx+zz), 2(yz-wx)
    (7, 2, -1), (11, 1, 1), (5, 10, 1),  # 2(xz-wy), 2(yz+wx), 1-2(xx+yy)
)  # fmt: skip
_TABLES: dict[tuple, tuple[Tensor, ...]] = {}


def _tables(kind: str, conj: bool, like: Tensor) -> tuple[Tensor, ...]:
    """Index and sign constants of ``kind`` (``mul``/``mat``/``yaw``) on ``like``'s device and dtype,
    built once per device and dtype (callers must not write to them)."""
    dev, dtype = like.device, like.dtype
    return device_constant(_TABLES, (kind, conj, dev, dtype),
                           lambda: _build_tables(kind, conj, dev, dtype))  # fmt: skip


def _build_tables(kind: str, conj: bool, dev: torch.device, dtype: torch.dtype) -> tuple:
    if kind == "yaw":  # quat_mul_yaw: (z, y, x, w) with signs (−, −, +, +)
        return (torch.tensor([3, 2, 1, 0], device=dev),
                torch.tensor([-1.0, -1.0, 1.0, 1.0], dtype=dtype, device=dev))  # fmt: skip
    if kind == "mul":  # terms m = 1..3 (term 0 is aw * b)
        terms = [(m, j, sg) for m in range(1, 4) for j, sg in _MUL_TERMS[m]]
        # conj(a) ⊗ b: a's vector part negated, i.e. terms m >= 1 flip sign
        return (
            torch.tensor([j for _, j, _ in terms], device=dev),
            torch.tensor([-sg if conj else sg for _, _, sg in terms], dtype=dtype, device=dev),
        )
    return (
        torch.tensor([a for a, _, _ in _MAT_TERMS], device=dev),
        torch.tensor([b for _, b, _ in _MAT_TERMS], device=dev),
        torch.tensor([sg for _, _, sg in _MAT_TERMS], dtype=dtype, device=dev),
        torch.tensor([k in (0, 4, 8) for k in range(9)], device=dev),
    )


def _hamilton(a: Tensor, b: Tensor, conj: bool) -> Tensor:
    perm, sign = _tables("mul", conj, b)
    bp = torch.index_select(b, -1, perm) * sign  # [..., 12]: signed permutations 1..3 of b
    t = a[..., 0:1] * b
    t = t + a[..., 1:2] * bp[..., 0:4]
    t = t + a[..., 2:3] * bp[..., 4:8]
    return t + a[..., 3:4] * bp[..., 8:12]


def quat_mul(a: Tensor, b: Tensor) -> Tensor:
    """Hamilton product ``a ⊗ b`` (apply ``b`` first, then ``a``); shapes broadcast ``[..., 4]``."""
    return _hamilton(a, b, conj=False)


def quat_conj_mul(a: Tensor, b: Tensor) -> Tensor:
    """``quat_conj(a) ⊗ b`` (the rotation from ``a`` to ``b`` in ``a``'s frame), bit-identical to
    ``quat_mul(quat_conj(a), b)``; shapes broadcast ``[..., 4]``."""
    return _hamilton(a, b, conj=True)


def quat_apply(q: Tensor, v: Tensor) -> Tensor:
    """Rotate vectors ``v [..., 3]`` by unit quaternions ``q [..., 4]``."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * torch.cross(u, v, dim=-1)
    return v + w * t + torch.cross(u, t, dim=-1)


def quat_apply_inverse(q: Tensor, v: Tensor) -> Tensor:
    """Rotate vectors ``v [..., 3]`` by the inverse of unit quaternions ``q [..., 4]``."""
    return quat_apply(quat_conj(q), v)


def quat_to_matrix(q: Tensor) -> Tensor:
    """Rotation matrices ``[..., 3, 3]`` of unit quaternions ``[..., 4]`` (columns = rotated axes).

    Entries 1 − 2(yy + zz), 2(xy − wz), ... (row-major) from the products q_i q_j, evaluated as
    written, in a few batched kernels.
    """
    ia, ib, sign, diag = _tables("mat", False, q)
    p = (q.unsqueeze(-1) * q.unsqueeze(-2)).flatten(-2)  # [..., 16]: q_i * q_j
    two_s = 2 * (torch.index_select(p, -1, ia) + torch.index_select(p, -1, ib) * sign)
    return torch.where(diag, 1 - two_s, two_s).unflatten(-1, (3, 3))


def matrix_to_quat(m: Tensor) -> Tensor:
    """Unit quaternions ``[..., 4]`` (``w >= 0``) of rotation matrices ``[..., 3, 3]``."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # Four candidate solutions; take the numerically largest denominator per element.
    cand = torch.stack(
        (
            torch.stack(
                (
                    1 + m00 + m11 + m22,
                    m[..., 2, 1] - m[..., 1, 2],
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 1, 0] - m[..., 0, 1],
                ),
                -1,
            ),
            torch.stack(
                (
                    m[..., 2, 1] - m[..., 1, 2],
                    1 + m00 - m11 - m22,
                    m[..., 0, 1] + m[..., 1, 0],
                    m[..., 0, 2] + m[..., 2, 0],
                ),
                -1,
            ),
            torch.stack(
                (
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 0, 1] + m[..., 1, 0],
                    1 - m00 + m11 - m22,
                    m[..., 1, 2] + m[..., 2, 1],
                ),
                -1,
            ),
            torch.stack(
                (
                    m[..., 1, 0] - m[..., 0, 1],
                    m[..., 0, 2] + m[..., 2, 0],
                    m[..., 1, 2] + m[..., 2, 1],
                    1 - m00 - m11 + m22,
                ),
                -1,
            ),
        ),
        dim=-2,
    )  # [..., 4 candidates, 4]
    diag = torch.stack(
        (1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22), -1
    )
    best = diag.argmax(dim=-1, keepdim=True)
    q = torch.gather(cand, -2, best.unsqueeze(-1).expand(*best.shape, 4)).squeeze(-2)
    return quat_canonical(quat_normalize(q))


def quat_canonical(q: Tensor) -> Tensor:
    """The representative with ``w >= 0`` of the same rotation."""
    return torch.where(q[..., :1] < 0, -q, q)


def quat_from_axis_angle(axis: Tensor, angle: Tensor) -> Tensor:
    """Quaternion of a rotation by ``angle [...]`` (rad) about unit ``axis [..., 3]``."""
    half = 0.5 * angle.unsqueeze(-1)
    return torch.cat([torch.cos(half), torch.sin(half) * axis], dim=-1)


def quat_from_rotvec(rotvec: Tensor) -> Tensor:
    """Exponential map: rotation vector ``[..., 3]`` (axis × angle, rad) to a unit quaternion."""
    angle = rotvec.norm(dim=-1, keepdim=True)
    half = 0.5 * angle
    # sin(x/2)/x -> 1/2 as x -> 0
    scale = torch.where(angle > 1e-6, torch.sin(half) / angle.clamp_min(1e-12), 0.5 - angle**2 / 48)
    return torch.cat([torch.cos(half), scale * rotvec], dim=-1)


def quat_to_rotvec(q: Tensor) -> Tensor:
    """Logarithm map: unit quaternion to the rotation vector ``[..., 3]`` with angle in [0, π]."""
    q = quat_canonical(q)
    v = q[..., 1:]
    sin_half = v.norm(dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(sin_half, q[..., :1])
    scale = torch.where(sin_half > 1e-7, angle / sin_half.clamp_min(1e-12), 2.0 + sin_half**2 / 3)
    return scale * v


def quat_angle_between(a: Tensor, b: Tensor) -> Tensor:
    """Geodesic angle (rad, in [0, π]) between the rotations ``a`` and ``b``; shape ``[...]``."""
    dot = (a * b).sum(-1).abs().clamp(max=1.0)
    return 2.0 * torch.acos(dot)


def yaw_from_quat(q: Tensor) -> Tensor:
    """Heading (rad) of the rotated x axis about world z; shape ``[...]``."""
    w, x, y, z = q.unbind(-1)
    return torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quat_from_yaw(yaw: Tensor) -> Tensor:
    """Quaternion of a rotation by ``yaw [...]`` (rad) about world z."""
    half = 0.5 * yaw
    zero = torch.zeros_like(half)
    return torch.stack((torch.cos(half), zero, zero, torch.sin(half)), dim=-1)


def quat_yaw_only(q: Tensor) -> Tensor:
    """The heading part of ``q``: a pure z rotation with the same yaw."""
    return quat_from_yaw(yaw_from_quat(q))


def quat_slerp(q0: Tensor, q1: Tensor, t: Tensor) -> Tensor:
    """Spherical interpolation along the shorter arc; ``t [...]`` in [0, 1]."""
    t = t.unsqueeze(-1)
    dot = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(dot < 0, -q1, q1)
    dot = dot.abs().clamp(max=1.0)
    theta = torch.acos(dot)
    sin_theta = torch.sin(theta)
    near = sin_theta < 1e-6
    w0 = torch.where(near, 1 - t, torch.sin((1 - t) * theta) / sin_theta.clamp_min(1e-12))
    w1 = torch.where(near, t, torch.sin(t * theta) / sin_theta.clamp_min(1e-12))
    return quat_normalize(w0 * q0 + w1 * q1)


def quat_make_continuous(q: Tensor, dim: int = 0) -> Tensor:
    """Flip signs along ``dim`` so neighbouring quaternions have a non-negative dot product."""
    q = q.movedim(dim, 0)
    dots = (q[1:] * q[:-1]).sum(-1)
    flips = torch.cumprod(torch.where(dots < 0, -1.0, 1.0).to(q.dtype), dim=0)
    signs = torch.cat([torch.ones_like(flips[:1]), flips], dim=0).unsqueeze(-1)
    return (q * signs).movedim(0, dim)


def angular_velocity_world(q0: Tensor, q1: Tensor, dt: float) -> Tensor:
    """World-frame angular velocity (rad/s) taking ``q0`` to ``q1`` in ``dt`` s: ``log(q1 q0⁻¹)/dt``."""
    return quat_to_rotvec(quat_mul(q1, quat_conj(q0))) / dt


def matrix_first_two_columns(q: Tensor) -> Tensor:
    """The first two columns of the rotation matrix of ``q``, flattened: shape ``[..., 6]``.

    Order: ``(R00, R10, R20, R01, R11, R21)``; a continuous 6-D rotation representation.
    """
    m = quat_to_matrix(q)
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def rotate_about_z(v: Tensor, cos_yaw: Tensor, sin_yaw: Tensor) -> Tensor:
    """Vectors ``v [..., 3]`` rotated about world z by the angle with ``cos_yaw``/``sin_yaw [...]``.

    Element-wise (no quaternion algebra): the cheap form of ``quat_apply(quat_from_yaw(ψ), v)``.
    """
    x, y, z = v.unbind(-1)
    c, s = cos_yaw, sin_yaw
    while c.dim() < x.dim():  # e.g. one angle [N] for [N, B] vectors
        c, s = c.unsqueeze(-1), s.unsqueeze(-1)
    return torch.stack((c * x - s * y, s * x + c * y, z), dim=-1)


def quat_mul_yaw(cos_half: Tensor, sin_half: Tensor, q: Tensor) -> Tensor:
    """``quat_from_yaw(ψ) ⊗ q`` from ``cos(ψ/2)``, ``sin(ψ/2)`` ``[...]`` and ``q [..., 4]``.

    ``c·q + s·(−z, −y, x, w)``: the products and sums of ``(c w − s z, c x − s y, c y + s x,
    c z + s w)`` in four kernels.
    """
    perm, sign = _tables("yaw", False, q)
    extra = q.dim() - cos_half.dim()  # e.g. one angle [N] for [N, B] quaternions
    c = cos_half.reshape(*cos_half.shape, *([1] * extra))
    s = (sin_half.unsqueeze(-1) * sign).reshape(*sin_half.shape, *([1] * (extra - 1)), 4)
    return q * c + torch.index_select(q, -1, perm) * s
