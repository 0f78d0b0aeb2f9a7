"""Curriculum: promote/demote, proportions, compatibility rule, spawns, checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pgmt.terrain import FAMILIES, CurriculumConfig
from pgmt.terrain.curriculum import TerrainCurriculum
from terrain_helpers import small_terrain

F = {name: k for k, name in enumerate(FAMILIES)}


def _curr(n=16, **kw):
    return TerrainCurriculum(small_terrain(), CurriculumConfig(**kw), n, device="cpu", seed=5)


def test_promote_on_completion_demote_on_failure_and_clamp():
    cur = _curr(6, reroll_at_max=False)
    cur.level[:] = torch.tensor([0, 0, 4, 4, 9, 9])
    ids = torch.arange(6)
    completed = torch.tensor([True, False, True, False, True, False])
    failed = torch.tensor([False, True, False, True, False, True])
    cur.update(ids, completed, failed)
    assert cur.level.tolist() == [1, 0, 5, 3, 9, 8]
    cur.update(torch.tensor([2]), torch.tensor([True]), torch.tensor([True]))  # both: no change
    assert int(cur.level[2]) == 5
    cur.update(torch.tensor([0]), torch.tensor([False]), torch.tensor([False]))  # neither
    assert int(cur.level[0]) == 1


def test_completing_the_top_level_rerolls_the_level():
    cur = _curr(2000)
    cur.level[:] = 9
    ids = torch.arange(2000)
    cur.update(ids, torch.ones(2000, dtype=torch.bool), torch.zeros(2000, dtype=torch.bool))
    counts = torch.bincount(cur.level, minlength=10)
    assert (counts > 120).all()  # uniform over the ten levels


def test_family_proportions_and_columns():
    t = small_terrain()
    n = 20000
    cur = _curr(n, init_max_level=3)
    frac = torch.bincount(cur.family, minlength=5).double() / n
    want = torch.tensor([1, 2, 2, 1, 1], dtype=torch.float64) / 7  # the terrain's column shares
    torch.testing.assert_close(frac, want, atol=0.012, rtol=0)
    assert cur.level.min() == 0 and cur.level.max() == 3
    cols_of = {f: set(t.family_columns(FAMILIES[f]).tolist()) for f in range(5)}
    assert all(
        int(c) in cols_of[int(f)] for f, c in zip(cur.family[:500], cur.col[:500], strict=True)
    )
    # both stairs columns (pyramid and pit) get used
    assert set(cur.col[cur.family == F["stairs"]].tolist()) == cols_of[F["stairs"]]
    own = _curr(n, proportions={"flat": 0.5, "rough": 0.5})
    frac = torch.bincount(own.family, minlength=5).double() / n
    assert frac[F["flat"]] == pytest.approx(0.5, abs=0.015) and frac[F["stairs"]] == 0


def test_tile_centre_is_the_centre_of_each_envs_tile():
    t = small_terrain()
    cur = _curr(50)
    ids = torch.arange(50)
    centre = torch.as_tensor(t.tile_center_w(cur.level.numpy(), cur.col.numpy()),
                             dtype=torch.float32)  # fmt: skip
    torch.testing.assert_close(cur.tile_centre_w(ids), centre, rtol=0, atol=0)
    lv, col = t.tile_at(cur.tile_centre_w(ids).numpy())
    np.testing.assert_array_equal(lv, cur.level.numpy())
    np.testing.assert_array_equal(col, cur.col.numpy())


def test_given_uniforms_pick_the_column():
    t = small_terrain()
    cur = _curr(3)
    ids = torch.arange(3)
    # make_compatible's second uniform picks the column: u in [k/n, (k+1)/n) -> k-th column
    stairs = t.family_columns("stairs")
    cur.family[:] = F["stairs"]
    allow_all = torch.full((3, len(FAMILIES)), 9)
    u = torch.tensor([[0.3, 0.0], [0.3, 0.99], [0.3, 0.49]])
    cur.make_compatible(ids, allow_all, u=u)
    want_cols = [stairs[int(x * len(stairs))] for x in u[:, 1].tolist()]
    assert cur.col.tolist() == want_cols and len(set(want_cols)) == 2


def test_given_uniforms_reroll_the_top_level():
    cur = _curr(3)  # 10 levels: u0 in [k/10, (k+1)/10) rerolls a completed top level to k
    cur.level[:] = 9
    u = torch.tensor([[0.0, 0.5], [0.55, 0.5], [0.999, 0.5]])
    done = torch.ones(3, dtype=torch.bool)
    cur.update(torch.arange(3), done, ~done, u=u)
    assert cur.level.tolist() == [0, 5, 9]
    with pytest.raises(ValueError, match=r"expected \[3, 2\]"):
        cur.update(torch.arange(3), done, ~done, u=u[:, :1])


def test_compatibility_rule_table():
    cur = _curr(4)
    table = cur.max_level_table(["ground", "dynamic", "locomotion"])
    #                          flat slopes stairs boxes rough
    assert table.tolist() == [[9, -1, -1, -1, 3], [9, 6, 5, 5, 9], [9, 9, 9, 9, 9]]
    with pytest.raises(ValueError, match="unknown families"):
        _curr(2, compat={"ground": {"lava": 1}}).max_level_table(["ground"])


def test_make_compatible_keeps_ground_motions_off_stairs_and_caps_levels():
    n = 3000
    cur = _curr(n, init_max_level=9)
    table = cur.max_level_table(["ground", "dynamic", "locomotion"])
    tag = torch.arange(n) % 3
    rows = table[tag]
    before = (cur.family.clone(), cur.level.clone())
    assert not bool(cur.compatible(torch.arange(n), rows).all())  # some pairs are invalid
    cur.make_compatible(torch.arange(n), rows)
    assert bool(cur.compatible(torch.arange(n), rows).all())
    ground = tag == 0
    assert set(cur.family[ground].tolist()) <= {F["flat"], F["rough"]}
    assert int(cur.level[ground & (cur.family == F["rough"])].max()) <= 3
    dyn = tag == 1
    assert int(cur.level[dyn & (cur.family == F["stairs"])].max()) <= 5
    assert int(cur.level[dyn & (cur.family == F["slopes"])].max()) <= 6
    # unrestricted tags and already valid pairs are left alone
    loco = tag == 2
    assert torch.equal(cur.family[loco], before[0][loco]) and torch.equal(
        cur.level[loco], before[1][loco]
    )
    ok_before = (rows.gather(1, before[0][:, None]).squeeze(1) >= before[1]) & (~loco)
    assert torch.equal(cur.family[ok_before], before[0][ok_before])
    # ground motions moved off a family are redrawn by proportion (flat 1 : rough 1 here)
    moved = ground & ~torch.isin(before[0], torch.tensor([F["flat"], F["rough"]]))
    share = (cur.family[moved] == F["flat"]).float().mean()
    assert 0.4 < float(share) < 0.6
    lv, col = small_terrain().tile_at(cur.tile_centre_w(torch.arange(n)).numpy())
    assert (small_terrain().tile_family[lv, col] == cur.family.numpy()).all()
    with pytest.raises(ValueError, match="allows no family"):
        cur.make_compatible(torch.tensor([0]), torch.full((1, 5), -1))


def test_stats_by_hand():
    cur = _curr(4)
    cur.family[:] = torch.tensor([F["flat"], F["flat"], F["stairs"], F["rough"]])
    cur.level[:] = torch.tensor([1, 9, 4, 9])
    s = cur.stats()
    assert s["terrain_level_mean"] == pytest.approx(23 / 4)
    assert s["terrain_frac_at_max"] == pytest.approx(0.5)
    assert s["terrain_level_mean/flat"] == pytest.approx(5.0)
    assert s["terrain_level_mean/stairs"] == pytest.approx(4.0)
    assert "terrain_level_mean/boxes" not in s


def test_state_dict_round_trip_continues_identically():
    a = _curr(64, init_max_level=5)
    ids = torch.arange(64)
    a.update(ids, torch.rand(64) > 0.5, torch.rand(64) > 0.7)
    state = a.state_dict()
    b = TerrainCurriculum(small_terrain(), CurriculumConfig(init_max_level=5), 64, "cpu", seed=99)
    b.load_state_dict(state)
    for cur in (a, b):
        cur.update(ids, ids % 2 == 0, ids % 3 == 0)
    torch.testing.assert_close(a.tile_centre_w(ids), b.tile_centre_w(ids), rtol=0, atol=0)
    assert torch.equal(a.level, b.level) and torch.equal(a.col, b.col)
    with pytest.raises(ValueError, match="envs"):
        _curr(8).load_state_dict(state)
