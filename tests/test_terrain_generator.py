"""Generator: layout, seeding, difficulty per level, the parameter table."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pgmt.terrain import FAMILIES, TerrainConfig, generate_terrain
from pgmt.terrain.families import PARAMS, level_params, table_markdown
from pgmt.terrain.generator import column_families, triangulated_upsample
from terrain_helpers import small_config, small_terrain


def _tile(t, level, col):
    rows, cols = t.tile_vertex_slices(level, col)
    return t.heights[rows, cols].astype(np.float64)


def test_same_seed_same_terrain_other_seed_differs():
    cfg = small_config()
    a, b, c = generate_terrain(cfg, 11), generate_terrain(cfg, 11), generate_terrain(cfg, 12)
    assert a.heights.dtype == np.float32
    np.testing.assert_array_equal(a.heights, b.heights)
    assert not np.array_equal(a.heights, c.heights)  # boxes and rough are random


def test_layout_rows_are_levels_columns_follow_proportions():
    t = small_terrain()
    assert t.tile_family.shape == (10, 7) and t.tile_level.shape == (10, 7)
    names = [FAMILIES[f] for f in t.tile_family[0]]
    assert names == ["flat", "slopes", "slopes", "stairs", "stairs", "boxes", "rough"]
    assert (t.tile_family == t.tile_family[0]).all()
    np.testing.assert_array_equal(t.tile_level, np.repeat(np.arange(10)[:, None], 7, 1))
    assert [t.tile_variant[0][c] for c in (1, 2, 3, 4)] == ["pyramid", "pit", "pyramid", "pit"]
    # default layout: 10 columns, 1/2/3/2/2 by the default proportions
    assert column_families(TerrainConfig()).count("stairs") == 3


def test_tile_geometry_centre_edges_and_border():
    t = small_terrain()
    r = t.resolution_m
    # centre of tile (level 4, col 2) by hand: border 1 m + 2.5 tiles, from the grid origin
    np.testing.assert_allclose(
        t.tile_center_w(4, 2), t.origin_xy_w + [1.0 + 2.5 * 6, 1.0 + 4.5 * 6]
    )
    assert t.height_at(t.origin_xy_w + [1.0 + 2.5 * 6, 1.0 + 4.5 * 6]) == pytest.approx(
        float(_tile(t, 4, 2)[60, 60])
    )
    for lv in range(t.num_levels):
        for c in range(t.num_cols):
            h = _tile(t, lv, c)
            band = round(0.25 / r)  # tile_margin_m: every tile meets its neighbours at z = 0
            assert np.abs(h[: band + 1]).max() == 0 and np.abs(h[-band - 1 :]).max() == 0
            assert np.abs(h[:, : band + 1]).max() == 0 and np.abs(h[:, -band - 1 :]).max() == 0
    nb = t.n_border
    assert np.abs(t.heights[:nb]).max() == 0 and np.abs(t.heights[:, -nb:]).max() == 0
    lv, col = t.tile_at(np.array([t.tile_center_w(4, 2), t.origin_xy_w + 0.5]))
    assert lv.tolist() == [4, -1] and col.tolist() == [2, -1]


def _max_slope_deg(h, r):
    gy, gx = np.gradient(h, r)
    return math.degrees(math.atan(np.hypot(gx, gy).max()))


def _max_step(h):
    return max(np.abs(np.diff(h, axis=0)).max(), np.abs(np.diff(h, axis=1)).max())


def test_difficulty_grows_with_level_measured_on_the_grid():
    t = small_terrain()
    r = t.resolution_m
    cols = {f: t.family_columns(f) for f in FAMILIES}
    slope = [_max_slope_deg(_tile(t, lv, cols["slopes"][0])[5:-5, 5:-5], r) for lv in range(10)]
    # faces away from the ridges: the incline of the pyramid
    face = [
        math.degrees(
            math.atan(abs(np.diff(_tile(t, lv, cols["slopes"][0])[60, 85:110]).mean()) / r)
        )
        for lv in range(10)
    ]
    riser = [_max_step(_tile(t, lv, cols["stairs"][0])) for lv in range(10)]
    boxes = [_tile(t, lv, cols["boxes"][0]).max() for lv in range(10)]
    rough = [np.ptp(_tile(t, lv, cols["rough"][0])) for lv in range(10)]
    for name, v in {"slope": face, "riser": riser, "boxes": boxes, "rough": rough}.items():
        assert all(b > a for a, b in zip(v, v[1:], strict=False)), (name, v)
    assert all(s >= f - 1e-6 for s, f in zip(slope, face, strict=True))
    assert face[9] == pytest.approx(25.0, abs=0.01) and face[0] == pytest.approx(2.5, abs=0.01)
    assert riser[9] == pytest.approx(0.23, abs=1e-6)
    assert 0.05 < rough[9] <= 0.10 + 1e-9
    assert _tile(t, 9, cols["flat"][0]).max() == 0


def test_boxes_reach_the_real_robots_037m_at_top_level():
    t = small_terrain()
    h = _tile(t, 9, t.family_columns("boxes")[0])
    tops = np.unique(h[h > 0])
    assert tops.min() >= 0.37 and tops.max() <= 0.42
    assert h.max() >= 0.37
    assert level_params("boxes", 9)["height_min_m"] >= 0.37


def test_centre_platform_is_flat_on_structured_tiles():
    t = small_terrain()
    plat = round(t.cfg.platform_half_m / t.resolution_m)
    for fam in ("flat", "slopes", "stairs", "boxes"):
        for c in t.family_columns(fam):
            for lv in (0, 9):
                h = _tile(t, lv, c)
                mid = h.shape[0] // 2
                centre = h[mid - plat + 2 : mid + plat - 1, mid - plat + 2 : mid + plat - 1]
                assert np.ptp(centre) == 0, (fam, lv, c)


def test_param_table_is_the_single_source_and_monotone():
    md = table_markdown()
    assert md.count("\n") == 2 + sum(max(1, len(p)) for p in PARAMS.values())
    assert "| boxes | `height_min_m`" in md and "| 0.37 |" in md
    for fam, params in PARAMS.items():
        for name, p in params.items():
            vals = [level_params(fam, lv)[name] for lv in range(10)]
            assert vals[0] == pytest.approx(p.at_l0) and vals[-1] == pytest.approx(p.at_top)
            steps = np.diff(vals)
            assert (steps >= -1e-12).all() or (steps <= 1e-12).all()
    with pytest.raises(ValueError, match="unknown terrain family"):
        level_params("lava", 0)
    with pytest.raises(ValueError, match="outside"):
        level_params("stairs", 10)


def test_bad_config_is_rejected_with_the_fix():
    with pytest.raises(ValueError, match="multiple of resolution_m"):
        generate_terrain(small_config(tile_size_m=6.03), 0)
    with pytest.raises(ValueError, match="unknown families"):
        generate_terrain(small_config(proportions={"lava": 1.0}), 0)
    with pytest.raises(TypeError, match="TerrainConfig"):
        generate_terrain({"tile_size_m": 8}, 0)


def test_triangulated_upsample_matches_hand_values():
    coarse = np.array(
        [[0.0, 1.0], [2.0, 7.0]]
    )  # rows = y: h(x0,y0)=0 h(x1,y0)=1 h(x0,y1)=2 h(x1,y1)=7
    fine = triangulated_upsample(coarse, 2)
    # lower-right triangle (x0,y0),(x1,y0),(x1,y1): at (tx, ty) = (0.5, 0) -> 0.5, (1, 0.5) -> 4
    assert fine[0, 1] == pytest.approx(0.5) and fine[1, 2] == pytest.approx(4.0)
    assert fine[1, 1] == pytest.approx(3.5)  # on the (x0,y0)-(x1,y1) diagonal: (0 + 7) / 2
    # upper-left triangle (x0,y0),(x0,y1),(x1,y1): at (0, 0.5) -> 1, (0.5, 1) -> 4.5
    assert fine[1, 0] == pytest.approx(1.0) and fine[2, 1] == pytest.approx(4.5)
    np.testing.assert_array_equal(fine[::2, ::2], coarse)


def test_triangulation_is_mujocos():
    mujoco = pytest.importorskip("mujoco")
    coarse = np.array([[0.0, 0.3], [0.5, 1.0]])
    spec = mujoco.MjSpec()
    spec.add_hfield(name="h", size=[1, 1, 1, 0.5], nrow=2, ncol=2, userdata=coarse.ravel().tolist())
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="h")
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    fine = triangulated_upsample(coarse, 4)
    gid = np.zeros(1, np.int32)
    for iy in range(5):
        for ix in range(5):
            p = np.array([-1 + ix * 0.5, -1 + iy * 0.5, 3.0])
            z = 3.0 - mujoco.mj_ray(m, d, p, np.array([0, 0, -1.0]), None, 1, -1, gid)
            assert z == pytest.approx(fine[iy, ix], abs=1e-6), (ix, iy)
