"""Elevation map: hand-computed heights on stairs, yaw convention, corruption parts, replay."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from pgmt.terrain import ElevationConfig
from pgmt.terrain.elevation import ElevationMap, HeightGrid
from pgmt.terrain.families import level_params
from terrain_helpers import small_config, small_terrain

OFF = dict(
    noise_std_m=0.0, offset_max_m=0.0, dropout_prob=0.0, delay_min_frames=0, delay_max_frames=0
)


def _stairs_height(u: float, v: float, step: float, tread: float) -> float:
    """Pyramid stairs of a 6 m tile by hand: 0.25 m flat edge band, the centre platform."""
    inner, plat = 3.0 - 0.25, small_config().platform_half_m
    n_steps = math.floor((inner - plat) / tread + 1e-9)
    d = max(abs(u), abs(v))
    return step * min(max(math.ceil((inner - d) / tread - 1e-9), 0), n_steps)


def test_map_matches_hand_computed_stairs_at_a_known_pose_and_yaw():
    t = small_terrain()
    col = int(t.family_columns("stairs")[0])
    assert t.tile_variant[7][col] == "pyramid"
    p = level_params("stairs", 7)
    centre = t.tile_center_w(7, col)
    off_u, off_v, z_anchor, yaw = 1.55, -0.35, 2.0, 0.5
    emap = ElevationMap(t, ElevationConfig(**OFF), num_envs=2, device="cpu", seed=0)
    anchor = torch.tensor(
        [[centre[0] + off_u, centre[1] + off_v, z_anchor]] * 2, dtype=torch.float32
    )
    got = emap.sample(anchor, torch.tensor([yaw, yaw]))[0].double().numpy()  # [21, 21]
    c, s = math.cos(yaw), math.sin(yaw)
    compared, levels = 0, set()
    for r in range(21):
        for k in range(21):
            x_b, y_b = (k - 10) * 0.1, (r - 10) * 0.1  # columns = forward x, rows = left y
            u, v = off_u + c * x_b - s * y_b, off_v + s * x_b + c * y_b
            d = max(abs(u), abs(v))
            want = _stairs_height(u, v, p["step_height_m"], p["tread_m"])
            scale = max(d, 1e-9)
            near = [
                _stairs_height(
                    u * (d + e) / scale, v * (d + e) / scale, p["step_height_m"], p["tread_m"]
                )
                for e in (-0.08, 0.08)
            ]
            if near[0] != want or near[1] != want:
                continue  # within 8 cm of a riser, where bilinear sampling ramps
            assert got[r, k] == pytest.approx(want - z_anchor, abs=1e-5), (r, k)
            compared += 1
            levels.add(round(want, 6))
    assert compared > 200 and len(levels) >= 4
    # facing the centre (yaw + pi) the ground ahead is higher, behind lower
    m = emap.sample_clean(anchor, torch.tensor([math.pi, math.pi]) + math.atan2(off_v, off_u))[0]
    assert m[10, 15:].mean() > m[10, 10] > m[10, :5].mean()


def test_yaw_quarter_turn_rotates_the_map():
    t = small_terrain()
    col = int(t.family_columns("boxes")[0])
    ctr = t.tile_center_w(9, col)
    emap = ElevationMap(t, ElevationConfig(**OFF), num_envs=1, device="cpu", seed=0)
    anchor = torch.tensor([[ctr[0] + 1.7, ctr[1] - 1.3, 0.8]], dtype=torch.float32)
    m0 = emap.sample_clean(anchor, torch.tensor([0.0]))
    m90 = emap.sample_clean(anchor, torch.tensor([math.pi / 2]))
    assert m0.std() > 0.05  # boxes in view
    torch.testing.assert_close(m90, torch.rot90(m0, 1, dims=(-2, -1)), atol=1e-4, rtol=0)
    np.testing.assert_allclose(emap.grid_xy_b[3, 7].numpy(), [-0.3, -0.7], atol=1e-7)


def test_height_grid_matches_numpy_terrain():
    t = small_terrain()
    xy = np.random.default_rng(0).uniform(t.origin_xy_w - 1, -t.origin_xy_w + 1, size=(500, 2))
    g = HeightGrid(t, "cpu")
    np.testing.assert_allclose(
        g.height_at(torch.tensor(xy, dtype=torch.float32)).numpy(), t.height_at(xy), atol=2e-5
    )
    lv, col = g.tile_at(torch.tensor(xy, dtype=torch.float32))
    lv_np, col_np = t.tile_at(xy)
    assert (lv.numpy() == lv_np).mean() > 0.99 and (col.numpy() == col_np).mean() > 0.99


def _poses(t, n, frame):
    """Anchors walking over the rough tiles (a different pose every frame)."""
    ctr = t.tile_center_w(np.arange(n) % t.num_levels, int(t.family_columns("rough")[0]))
    xy = ctr + 0.07 * frame * np.array([1.0, 0.4])
    anchor = np.concatenate([xy, np.full((n, 1), 0.8)], axis=1)
    return torch.tensor(anchor, dtype=torch.float32), torch.full((n,), 0.1 * frame)


def test_corruption_off_gives_the_clean_map():
    t = small_terrain()
    emap = ElevationMap(t, ElevationConfig(**OFF), num_envs=5, device="cpu", seed=1)
    for f in range(3):
        a, y = _poses(t, 5, f)
        torch.testing.assert_close(emap.sample(a, y), emap.sample_clean(a, y), rtol=0, atol=0)
        assert emap.valid.all()


def test_noise_only():
    t = small_terrain()
    emap = ElevationMap(
        t, ElevationConfig(**{**OFF, "noise_std_m": 0.02}), num_envs=64, device="cpu", seed=1
    )
    a, y = _poses(t, 64, 0)
    d1 = emap.sample(a, y) - emap.sample_clean(a, y)
    d2 = emap.sample(a, y) - emap.sample_clean(a, y)
    assert abs(float(d1.mean())) < 1e-3 and float(d1.std()) == pytest.approx(0.02, rel=0.02)
    assert float((d1 - d2).abs().mean()) > 0.01  # fresh noise every frame
    assert emap.valid.all()


def test_offset_only_is_constant_per_episode():
    t = small_terrain()
    emap = ElevationMap(
        t, ElevationConfig(**{**OFF, "offset_max_m": 0.05}), num_envs=32, device="cpu", seed=1
    )
    a, y = _poses(t, 32, 0)
    d1 = emap.sample(a, y) - emap.sample_clean(a, y)
    d2 = emap.sample(a, y) - emap.sample_clean(a, y)
    torch.testing.assert_close(d1, d2, atol=1e-6, rtol=0)
    per_env = d1[:, 0, 0]
    torch.testing.assert_close(d1, per_env[:, None, None].expand_as(d1), atol=1e-6, rtol=0)
    assert per_env.abs().max() <= 0.05 and per_env.std() > 0.01
    # uniform on [-offset_max_m, +offset_max_m]: both signs, spread over the range, mean near 0
    assert per_env.min() < -0.03 and per_env.max() > 0.03 and per_env.mean().abs() < 0.015
    emap.reset(torch.arange(32))
    d3 = emap.sample(a, y) - emap.sample_clean(a, y)
    assert float((d3[:, 0, 0] - per_env).abs().mean()) > 0.005  # redrawn for the new episodes


def test_dropout_only_marks_missing_cells():
    t = small_terrain()
    cfg = ElevationConfig(**{**OFF, "dropout_prob": 0.2, "missing_value": -9.0})
    emap = ElevationMap(t, cfg, num_envs=64, device="cpu", seed=1)
    a, y = _poses(t, 64, 0)
    m, clean = emap.sample(a, y), emap.sample_clean(a, y)
    miss = ~emap.valid
    assert float(miss.float().mean()) == pytest.approx(0.2, abs=0.015)
    assert (m[miss] == -9.0).all()
    torch.testing.assert_close(m[~miss], clean[~miss], rtol=0, atol=0)
    emap.sample(a, y)
    assert float((emap.valid != ~miss).float().mean()) > 0.2  # new cells go missing each frame


def test_delay_only_returns_older_frames_from_the_ring_buffer():
    t = small_terrain()
    cfg = ElevationConfig(**{**OFF, "delay_min_frames": 2, "delay_max_frames": 2})
    emap = ElevationMap(t, cfg, num_envs=3, device="cpu", seed=1)
    clean, out = [], []
    for f in range(6):
        a, y = _poses(t, 3, f)
        clean.append(emap.sample_clean(a, y))
        out.append(emap.sample(a, y))
    torch.testing.assert_close(out[0], clean[0])  # a new episode starts with its first frame
    torch.testing.assert_close(out[1], clean[0])
    for f in range(2, 6):
        torch.testing.assert_close(out[f], clean[f - 2])
    emap.reset(torch.tensor([1]))  # env 1 restarts: no stale frames from the last episode
    a, y = _poses(t, 3, 10)
    m = emap.sample(a, y)
    torch.testing.assert_close(m[1], emap.sample_clean(a, y)[1])
    torch.testing.assert_close(m[0], clean[4][0])


def test_delay_is_drawn_per_episode_within_bounds():
    t = small_terrain()
    cfg = ElevationConfig(**{**OFF, "delay_min_frames": 1, "delay_max_frames": 3})
    emap = ElevationMap(t, cfg, num_envs=400, device="cpu", seed=1)
    counts = torch.bincount(emap.delay_frames, minlength=4)
    assert counts[0] == 0 and (counts[1:] > 100).all()


def test_same_episode_id_replays_the_same_corruption_anywhere():
    t = small_terrain()
    cfg = ElevationConfig(
        noise_std_m=0.02,
        offset_max_m=0.03,
        dropout_prob=0.1,
        delay_min_frames=0,
        delay_max_frames=2,
    )
    a_map = ElevationMap(t, cfg, num_envs=4, device="cpu", seed=7)
    b_map = ElevationMap(t, cfg, num_envs=9, device="cpu", seed=7)
    c_map = ElevationMap(t, cfg, num_envs=4, device="cpu", seed=8)
    a_map.reset(torch.tensor([1]), episode_ids=torch.tensor([123456789012]))
    b_map.reset(torch.tensor([6, 2]), episode_ids=torch.tensor([123456789012, 5]))
    c_map.reset(torch.tensor([1]), episode_ids=torch.tensor([123456789012]))
    for f in range(5):
        pa, ya = _poses(t, 4, f)
        pb, yb = _poses(t, 9, f + 3)  # other envs elsewhere
        pb[6], yb[6] = pa[1], ya[1]
        ma, mb, mc = a_map.sample(pa, ya), b_map.sample(pb, yb), c_map.sample(pa, ya)
        torch.testing.assert_close(ma[1], mb[6], rtol=0, atol=0)
        assert torch.equal(a_map.valid[1], b_map.valid[6])
        assert not torch.equal(ma[1], mc[1])  # another seed, another stream


def test_bad_shapes_and_config_raise():
    t = small_terrain()
    emap = ElevationMap(t, ElevationConfig(), num_envs=2, device="cpu", seed=0)
    with pytest.raises(ValueError, match=r"\[2, 3\]"):
        emap.sample(torch.zeros(3, 3), torch.zeros(3))
    with pytest.raises(ValueError, match="dropout_prob"):
        ElevationMap(t, ElevationConfig(dropout_prob=1.0), num_envs=2)
    with pytest.raises(ValueError, match="delay"):
        ElevationMap(t, ElevationConfig(delay_min_frames=3, delay_max_frames=1), num_envs=2)
