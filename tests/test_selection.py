"""Env selections: a bool mask does what its indices do, in `pgmt.selection` and in the
terrain parts that take either form (the sync-free env step relies on it)."""

from __future__ import annotations

import torch

from pgmt.selection import is_mask, put, rows, take
from pgmt.terrain import CurriculumConfig, ElevationConfig
from pgmt.terrain.curriculum import TerrainCurriculum
from pgmt.terrain.elevation import ElevationMap
from terrain_helpers import small_terrain

N = 8
IDS = torch.tensor([1, 4, 6])
MASK = torch.zeros(N, dtype=torch.bool)
MASK[IDS] = True


def test_take_and_put_agree_between_forms():
    buf = torch.arange(N * 3, dtype=torch.float32).reshape(N, 3)
    assert is_mask(MASK) and not is_mask(IDS)
    assert rows(MASK) == N and rows(IDS) == 3
    assert take(buf, MASK) is buf and torch.equal(take(buf, IDS), buf[IDS])
    by_ids, by_mask = buf.clone(), buf.clone()
    put(by_ids, IDS, -buf[IDS])
    put(by_mask, MASK, -buf)  # values for every row; only the masked ones land
    assert torch.equal(by_ids, by_mask)
    assert torch.equal(by_mask[~MASK], buf[~MASK]) and torch.equal(by_mask[MASK], -buf[MASK])
    put(by_mask, MASK, 0.0)  # scalars too
    assert torch.all(by_mask[MASK] == 0) and torch.equal(by_mask[~MASK], buf[~MASK])


def test_mask_put_writes_in_place_and_broadcasts_like_indices():
    """A mask write keeps the buffer (the CUDA graphs hold its address), takes Python scalars of
    the buffer's kind, and broadcasts the mask over trailing dims as indices select rows."""
    counts = torch.arange(N, dtype=torch.long)
    for sel in (IDS, MASK):
        out = counts.clone()
        ptr = out.data_ptr()
        put(out, sel, take(torch.full((N,), 7), sel))
        assert out.data_ptr() == ptr and out.dtype == torch.long
        assert out[IDS].tolist() == [7, 7, 7] and torch.equal(out[~MASK], counts[~MASK])
        put(out, sel, -1)
        assert out[IDS].tolist() == [-1, -1, -1] and torch.equal(out[~MASK], counts[~MASK])
    buf = torch.zeros(N, 2, 3)
    value = torch.arange(N * 6, dtype=torch.float32).reshape(N, 2, 3)
    by_ids, by_mask = buf.clone(), buf.clone()
    put(by_ids, IDS, value[IDS])
    put(by_mask, MASK, value)
    assert torch.equal(by_ids, by_mask) and torch.equal(by_mask[IDS], value[IDS])
    put(by_mask, MASK, 0.5)
    assert torch.all(by_mask[IDS] == 0.5) and torch.all(by_mask[~MASK] == 0)


def _curriculum() -> TerrainCurriculum:
    return TerrainCurriculum(small_terrain(), CurriculumConfig(reroll_at_max=False), N, "cpu", 3)


def test_curriculum_mask_updates_only_masked_envs_as_indices_do():
    a, b = _curriculum(), _curriculum()
    completed = torch.tensor([True, False, True, False, True, False, True, False])
    failed = ~completed
    a.update(IDS, completed[IDS], failed[IDS])
    b.update(MASK, completed, failed)
    # levels follow the same rule; unmasked envs keep level and column
    assert torch.equal(a.level, b.level)
    fresh = _curriculum()
    assert torch.equal(b.level[~MASK], fresh.level[~MASK])
    assert torch.equal(b.col[~MASK], fresh.col[~MASK])
    # columns are redrawn within each env's family (draw counts differ between the forms)
    for cur in (a, b):
        fam_of_col = torch.as_tensor(small_terrain().tile_family[0])[cur.col]
        assert torch.equal(fam_of_col, cur.family)
    assert b.tile_centre_w(MASK).shape == (N, 2) and a.tile_centre_w(IDS).shape == (3, 2)


def test_curriculum_make_compatible_by_mask():
    cur = _curriculum()
    before_family = cur.family.clone()
    cur.level[:] = 7
    table = torch.full((N, 5), 2, dtype=torch.long)  # every family allowed up to level 2
    table[:, 0] = -1  # flat excluded
    cur.make_compatible(MASK, table)
    assert torch.all(cur.level[MASK] == 2) and torch.all(cur.family[MASK] != 0)
    assert torch.all(cur.level[~MASK] == 7)
    assert torch.equal(cur.family[~MASK], before_family[~MASK])


def test_elevation_reset_by_mask_equals_reset_by_indices():
    cfg = ElevationConfig(offset_max_m=0.05, delay_min_frames=0, delay_max_frames=3)
    a = ElevationMap(small_terrain(), cfg, N, "cpu", seed=1)
    b = ElevationMap(small_terrain(), cfg, N, "cpu", seed=1)
    episode = torch.arange(N) * 7 + 100
    a.reset(IDS, episode_ids=episode[IDS])
    b.reset(MASK, episode_ids=episode)
    for name in ("offset_m", "delay_frames", "frame", "_episode_key", "_reset_count", "_fresh"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    anchor = torch.zeros(N, 3)
    anchor[:, 2] = 0.8
    torch.testing.assert_close(a.sample(anchor, torch.zeros(N)), b.sample(anchor, torch.zeros(N)))
