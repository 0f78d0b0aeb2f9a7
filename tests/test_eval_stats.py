"""Wilson intervals against known values and an independent float64 derivation."""

import math

import numpy as np
import pytest

from pgmt.eval.stats import Z_95, wilson_interval, wilson_intervals


def wilson_by_quadratic(k: int, n: int, z: float) -> tuple[float, float]:
    """Roots p of (p - k/n)^2 = z^2 p (1 - p) / n, solved as a quadratic in float64."""
    ph = k / n
    a = 1 + z * z / n
    b = -(2 * ph + z * z / n)
    c = ph * ph
    disc = math.sqrt(b * b - 4 * a * c)
    return (-b - disc) / (2 * a), (-b + disc) / (2 * a)


def test_known_value_8_of_10():
    lo, hi = wilson_interval(8, 10)
    assert (round(lo, 3), round(hi, 3)) == (0.490, 0.943)


@pytest.mark.parametrize(
    "k,n", [(8, 10), (0, 10), (10, 10), (1, 3), (83, 96), (800, 960), (5, 192)]
)
def test_matches_quadratic_roots(k, n):
    lo, hi = wilson_interval(k, n)
    elo, ehi = wilson_by_quadratic(k, n, Z_95)
    assert lo == pytest.approx(max(0.0, elo), abs=1e-12)
    assert hi == pytest.approx(min(1.0, ehi), abs=1e-12)
    assert lo <= k / n <= hi


def test_edges_and_vectorised():
    assert wilson_interval(0, 10)[0] == 0.0
    assert wilson_interval(10, 10)[1] == 1.0
    assert wilson_interval(0, 10)[1] == pytest.approx(0.27753279, abs=1e-7)
    k, n = np.array([8, 0, 3]), np.array([10, 10, 7])
    vec = wilson_intervals(k, n)
    for i in range(3):
        assert tuple(vec[i]) == pytest.approx(wilson_interval(int(k[i]), int(n[i])), abs=1e-12)


def test_z_is_the_95_percent_quantile():
    assert 0.5 * math.erfc(-Z_95 / math.sqrt(2)) == pytest.approx(0.975, abs=1e-12)


@pytest.mark.parametrize("k,n", [(0, 0), (11, 10), (-1, 5)])
def test_bad_counts(k, n):
    with pytest.raises(ValueError):
        wilson_interval(k, n)
