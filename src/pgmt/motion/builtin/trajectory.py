"""Smooth 1-D building blocks for kinematic clip generation (numpy, time in seconds)."""

from __future__ import annotations

import numpy as np


def min_jerk(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk blend ``10u³ − 15u⁴ + 6u⁵`` of ``u`` clipped to [0, 1] (zero velocity and
    acceleration at both ends)."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


def keyframe_track(t: np.ndarray, key_times, key_values) -> np.ndarray:
    """Values ``[T, D]`` at times ``t [T]`` through keyframes ``(key_times [M], key_values [M, D])``
    with minimum-jerk segments (rest at every key); held constant outside the keys."""
    kt = np.asarray(key_times, dtype=np.float64)
    kv = np.asarray(key_values, dtype=np.float64)
    if kv.ndim == 1:
        kv = kv[:, None]
    if np.any(np.diff(kt) <= 0):
        raise ValueError(f"key_times must increase strictly, got {kt}")
    idx = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, len(kt) - 2)
    u = (t - kt[idx]) / (kt[idx + 1] - kt[idx])
    s = min_jerk(u)[:, None]
    out = kv[idx] * (1 - s) + kv[idx + 1] * s
    out[t <= kt[0]] = kv[0]
    out[t >= kt[-1]] = kv[-1]
    return out


def hermite(t: np.ndarray, t0: float, t1: float, x0, v0, x1, v1) -> np.ndarray:
    """Cubic Hermite segment from ``(x0, v0)`` at ``t0`` to ``(x1, v1)`` at ``t1``; ``t`` clipped."""
    h = t1 - t0
    u = np.clip((t - t0) / h, 0.0, 1.0)
    h00 = 2 * u**3 - 3 * u**2 + 1
    h10 = u**3 - 2 * u**2 + u
    h01 = -2 * u**3 + 3 * u**2
    h11 = u**3 - u**2
    return h00 * x0 + h10 * h * v0 + h01 * x1 + h11 * h * v1


def gaussian_smooth(x: np.ndarray, sigma_frames: float) -> np.ndarray:
    """Gaussian smoothing along axis 0 with edge values held (``sigma_frames`` <= 0: a copy)."""
    if sigma_frames <= 0:
        return x.copy()
    r = int(np.ceil(3 * sigma_frames))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma_frames) ** 2)
    k /= k.sum()
    pad = np.concatenate([np.repeat(x[:1], r, 0), x, np.repeat(x[-1:], r, 0)], 0)
    flat = pad.reshape(pad.shape[0], -1)
    out = np.stack([np.convolve(flat[:, i], k, mode="valid") for i in range(flat.shape[1])], 1)
    return out.reshape(x.shape)
