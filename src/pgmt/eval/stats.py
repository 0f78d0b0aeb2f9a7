"""Interval estimates for rates.

The Wilson score interval for a binomial proportion ``k / n`` at confidence ``1 - a`` with
``z = Phi^-1(1 - a/2)`` (1.959963984540054 for 95 %)::

    centre    = (k + z^2 / 2) / (n + z^2)
    halfwidth = z * sqrt(k (n - k) / n + z^2 / 4) / (n + z^2)

It stays inside [0, 1] and is sensible at k = 0 and k = n, unlike the normal approximation.
"""

from __future__ import annotations

import math

import numpy as np

Z_95 = 1.959963984540054
"""Two-sided 95 % standard-normal quantile."""


def wilson_interval(k: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval ``(low, high)`` for ``k`` successes in ``n`` trials.

    Raises ``ValueError`` for ``n <= 0`` (no interval exists) or ``k`` outside ``[0, n]``.
    """
    k, n = _check_counts(k, n)
    z2 = z * z
    centre = (k + z2 / 2.0) / (n + z2)
    half = z * math.sqrt(k * (n - k) / n + z2 / 4.0) / (n + z2)
    return max(0.0, centre - half), min(1.0, centre + half)


def wilson_intervals(k: np.ndarray, n: np.ndarray, z: float = Z_95) -> np.ndarray:
    """Vectorised :func:`wilson_interval`: ``k [M], n [M]`` -> ``[M, 2]`` float64."""
    k = np.asarray(k, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    if k.shape != n.shape:
        raise ValueError(f"k shape {k.shape} != n shape {n.shape}; pass matching arrays")
    if np.any(n <= 0) or np.any(k < 0) or np.any(k > n):
        raise ValueError("wilson_intervals needs 0 <= k <= n and n > 0 for every entry")
    z2 = z * z
    centre = (k + z2 / 2.0) / (n + z2)
    half = z * np.sqrt(k * (n - k) / n + z2 / 4.0) / (n + z2)
    return np.stack([np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)], -1)


def _check_counts(k: int, n: int) -> tuple[int, int]:
    if int(k) != k or int(n) != n:
        raise TypeError(f"counts must be integers, got k={k!r}, n={n!r}")
    k, n = int(k), int(n)
    if n <= 0:
        raise ValueError(f"n={n}: a rate over no trials has no interval; report it as missing")
    if not 0 <= k <= n:
        raise ValueError(f"k={k} outside [0, n={n}]")
    return k, n
