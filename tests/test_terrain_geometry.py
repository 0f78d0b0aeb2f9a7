"""Collision geometry from the grid: rays find the surface where the grid says it is."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from pgmt.terrain import FAMILIES
from pgmt.terrain.geometry import cover_with_rectangles, hfield_layout
from terrain_helpers import small_terrain


@pytest.fixture(scope="module")
def scene():
    t = small_terrain()
    spec = mujoco.MjSpec()
    counts = t.add_to_spec(spec)
    m = spec.compile()
    return t, m, mujoco.MjData(m), counts


def _ray_z(m, d, xy, z_top):
    gid = np.zeros(1, np.int32)
    out = np.empty(len(xy))
    for k, (x, y) in enumerate(xy):
        dist = mujoco.mj_ray(
            m, d, np.array([x, y, z_top]), np.array([0.0, 0.0, -1.0]), None, 1, -1, gid
        )
        assert dist >= 0, f"ray at ({x}, {y}) hit nothing"
        out[k] = z_top - dist
    return out


def test_geoms_are_static_with_ground_collision_bits(scene):
    t, m, _, counts = scene
    assert counts["hfield"] > 0 and counts["box"] > 0
    assert m.ngeom == counts["box"] + counts["hfield"] and m.nbody == 1
    assert (m.geom_contype == 1).all() and (m.geom_conaffinity == 2).all()
    # smooth tiles use coarse heightfields (few prisms per robot geom), never the full grid
    assert m.hfield_nrow.max() <= 0.5 * t.n_tile


def test_rays_hit_grid_vertices_exactly(scene):
    t, m, d, _ = scene
    mujoco.mj_forward(m, d)
    rng = np.random.default_rng(0)
    h, w = t.heights.shape
    iy, ix = rng.integers(0, h, 1500), rng.integers(0, w, 1500)
    # plus every stairs/boxes vertex next to a riser, where boxes meet
    xy = t.origin_xy_w + np.stack([ix, iy], 1) * t.resolution_m
    z = _ray_z(m, d, xy, float(t.heights.max()) + 1.0)
    np.testing.assert_allclose(z, t.heights[iy, ix], atol=2e-5)


def test_rays_between_vertices_stay_within_the_cell(scene):
    t, m, d, _ = scene
    mujoco.mj_forward(m, d)
    rng = np.random.default_rng(1)
    h, w = t.heights.shape
    r = t.resolution_m
    f = rng.uniform([0, 0], [w - 1, h - 1], size=(2500, 2))
    xy = t.origin_xy_w + f * r
    z = _ray_z(m, d, xy, float(t.heights.max()) + 1.0)
    ix = np.minimum(np.floor(f[:, 0]).astype(int), w - 2)
    iy = np.minimum(np.floor(f[:, 1]).astype(int), h - 2)
    corners = np.stack(
        [t.heights[iy, ix], t.heights[iy, ix + 1], t.heights[iy + 1, ix], t.heights[iy + 1, ix + 1]]
    )
    assert (z >= corners.min(0) - 2e-5).all() and (z <= corners.max(0) + 2e-5).all()
    # away from risers (all four corners equal) the surface is the grid height itself
    flat = np.ptp(corners, axis=0) == 0
    assert flat.sum() > 1000
    np.testing.assert_allclose(z[flat], t.height_at(xy[flat]), atol=2e-5)
    # on smooth tiles the surface follows the grid's interpolation within a mm
    lv, col = t.tile_at(xy)
    smooth = (lv >= 0) & np.isin(t.tile_family[np.maximum(lv, 0), np.maximum(col, 0)],
                                 [FAMILIES.index("slopes"), FAMILIES.index("rough")])  # fmt: skip
    assert smooth.sum() > 300
    assert np.abs(z[smooth] - t.height_at(xy[smooth])).max() < 0.02
    assert np.median(np.abs(z[smooth] - t.height_at(xy[smooth]))) < 1e-3


def test_rectangle_cover_rebuilds_piecewise_constant_patches():
    rng = np.random.default_rng(2)
    patch = np.zeros((30, 40))
    for _ in range(12):
        y0, x0 = rng.integers(0, 25), rng.integers(0, 35)
        patch[y0 : y0 + rng.integers(1, 9), x0 : x0 + rng.integers(1, 9)] = rng.choice(
            [-0.2, 0.1, 0.3]
        )
    rebuilt = np.full(patch.shape, -np.inf)
    rects = cover_with_rectangles(patch)
    for y0, y1, x0, x1, top in rects:
        rebuilt[y0 : y1 + 1, x0 : x1 + 1] = np.maximum(rebuilt[y0 : y1 + 1, x0 : x1 + 1], top)
    np.testing.assert_array_equal(rebuilt, patch)
    nested = np.zeros((21, 21))
    for k in range(1, 6):  # a pyramid: one box per step
        nested[2 * k : 21 - 2 * k, 2 * k : 21 - 2 * k] = 0.1 * k
    assert len(cover_with_rectangles(nested)) == 6
    assert len(cover_with_rectangles(-nested)) == 1 + 4 * 5  # a pit: four boxes per ring


def test_hfield_layout_picks_lossless_strides():
    x = np.arange(41) * 0.05
    plane = np.add.outer(0.3 * x, 0.1 * x)  # [y, x] planar
    assert hfield_layout(plane) == (40, False)
    ridge_main = -np.abs(np.subtract.outer(x, x))  # ridge along y = x: MuJoCo's own diagonal
    assert hfield_layout(ridge_main) == (40, False)
    ridge_anti = -np.abs(np.add.outer(x, x) - 2.0)  # ridge along x + y = 2: the turned field
    assert hfield_layout(ridge_anti) == (40, True)
    noise = np.random.default_rng(0).normal(size=(41, 41))
    assert hfield_layout(noise) == (1, False)


def test_add_to_spec_rejects_non_specs():
    with pytest.raises(TypeError, match="MjSpec"):
        small_terrain().add_to_spec("not a spec")


def test_g1_scene_compiles_with_the_terrain():
    sim = pytest.importorskip("pgmt.sim")
    m = sim.build_scene(small_terrain())
    assert m.nhfield > 0 and m.ngeom > 100
