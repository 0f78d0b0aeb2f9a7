"""`pgmt.envs.ground.GroundGrid` against the terrain's own float64 NumPy look-up."""

import numpy as np
import pytest
import torch

from pgmt.envs.ground import GroundGrid
from pgmt.terrain import TerrainConfig, generate_terrain


@pytest.fixture(scope="module")
def terrain():
    return generate_terrain(
        TerrainConfig(tile_size_m=4.0, num_levels=3, num_cols=5, border_m=1.0), seed=0
    )


def _points(terrain, shape, margin_m=1.0, seed=0):
    """Uniform world points ``shape + (2,)`` (float64) over the grid and ``margin_m`` beyond it
    (clamped to the edge there)."""
    rows, cols = terrain.heights.shape
    lo = terrain.origin_xy_w - margin_m
    hi = terrain.origin_xy_w + np.array([cols - 1, rows - 1]) * terrain.resolution_m + margin_m
    return np.random.default_rng(seed).uniform(lo, hi, size=(*shape, 2))


def test_bilinear_heights_match_the_float64_reference(terrain):
    grid = GroundGrid.from_terrain(terrain, "cpu")
    xy = _points(terrain, (64, 7))
    got = grid.height_at(torch.as_tensor(xy, dtype=torch.float32))
    assert got.shape == (64, 7) and got.dtype == torch.float32
    # float32 world coordinates (~1e-6 m) times the steepest slopes give a few 1e-6 m
    np.testing.assert_allclose(got.numpy(), terrain.height_at(xy), rtol=0, atol=2e-5)
    assert (np.abs(xy - terrain.origin_xy_w) > 0.5).any()  # some points lie off the grid


def test_grid_nodes_and_edges_are_exact(terrain):
    grid = GroundGrid.from_terrain(terrain, "cpu")
    rows, cols = terrain.heights.shape
    ix = np.array([0, 1, cols // 2, cols - 2, cols - 1])
    iy = np.array([0, rows - 1, rows // 3, 1, rows - 2])
    nodes = terrain.origin_xy_w + np.stack((ix, iy), -1) * terrain.resolution_m
    got = grid.height_at(torch.as_tensor(nodes, dtype=torch.float32))
    np.testing.assert_allclose(got.numpy(), terrain.heights[iy, ix], rtol=0, atol=1e-6)
    # beyond the last node the height is the edge's, on either side
    far = torch.as_tensor(terrain.origin_xy_w - 50.0, dtype=torch.float32)
    assert grid.height_at(far).item() == pytest.approx(float(terrain.heights[0, 0]), abs=1e-6)


def test_spread_is_max_minus_min_over_the_yawed_patch(terrain):
    grid = GroundGrid.from_terrain(terrain, "cpu")
    xy = _points(terrain, (32,), margin_m=0.0, seed=1)
    yaw = np.random.default_rng(2).uniform(-np.pi, np.pi, size=32)
    a, b = 0.12, 0.05
    # the patch's centre and corners, rotated by yaw, by hand
    local = np.array([[0, 0], [a, b], [a, -b], [-a, b], [-a, -b]])
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    pts = xy[:, None] + np.stack((c * local[:, 0] - s * local[:, 1],
                                  s * local[:, 0] + c * local[:, 1]), -1)  # fmt: skip
    heights = terrain.height_at(pts)
    expected = heights.max(-1) - heights.min(-1)
    got = grid.spread_at(torch.as_tensor(xy, dtype=torch.float32),
                         torch.as_tensor(yaw, dtype=torch.float32), (a, b))  # fmt: skip
    np.testing.assert_allclose(got.numpy(), expected, rtol=0, atol=4e-5)
    assert expected.max() > 0.01  # some patches straddle steps or slopes


def test_bad_grid_shape():
    with pytest.raises(ValueError, match=r"\[H, W\] with H, W >= 2"):
        GroundGrid(np.zeros((1, 5)), (0.0, 0.0), 0.1, "cpu")
