"""Matched episode specs: determinism, layout, prefix stability, hashing."""

import numpy as np
import pytest

from pgmt.eval.protocol import counter_uniform, episode_specs, field_id, pick, splitmix64

FAM = ("flat", "slopes", "stairs", "boxes", "rough")
LEV = tuple(range(10))
GROUPS = ("loco", "loco", "loco", "upper", "upper", "dyn", "ground", "ground")
MASK64 = (1 << 64) - 1


def splitmix64_py(state: int) -> int:
    """Reference splitmix64 (one output from ``state``) in Python integers."""
    z = (state + 0x9E3779B97F4A7C15) & MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
    return z ^ (z >> 31)


def test_splitmix64_matches_reference():
    assert splitmix64_py(0) == 0xE220A8397B1DCDAF  # first output of splitmix64 seeded with 0
    xs = np.array([0, 1, 12345, MASK64, 0x9E3779B97F4A7C15], dtype=np.uint64)
    got = splitmix64(xs)
    assert [int(v) for v in got] == [splitmix64_py(int(x)) for x in xs]


def test_field_id_is_fnv1a():
    assert field_id("") == 0xCBF29CE484222325
    assert field_id("a") == 0xAF63DC4C8601EC8C  # published FNV-1a 64 test vector


def test_same_inputs_same_specs_and_structure():
    a = episode_specs(3, 8, FAM, LEV, GROUPS)
    b = episode_specs(3, 8, FAM, LEV, GROUPS)
    for f in ("family_id", "level", "clip_id", "start_fraction", "tile_u", "rand_seed"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert len(a) == 5 * 10 * 8
    cells = a.family_id * 10 + a.level
    assert np.all(np.bincount(cells, minlength=50) == 8)
    assert set(a.family.tolist()) == set(FAM)
    c = episode_specs(4, 8, FAM, LEV, GROUPS)
    assert not np.array_equal(a.start_fraction, c.start_fraction)


def test_episode_i_does_not_depend_on_episodes_per_cell():
    small = episode_specs(11, 4, FAM, LEV, GROUPS)
    big = episode_specs(11, 24, FAM, LEV, GROUPS)
    n = len(small)
    for f in (
        "family_id",
        "level",
        "clip_id",
        "motion_group",
        "start_fraction",
        "tile_u",
        "rand_seed",
    ):
        np.testing.assert_array_equal(getattr(small, f), getattr(big, f)[:n])


def test_default_scale_balances_motion_groups():
    s = episode_specs(0, 192, FAM, LEV, GROUPS)
    assert len(s) == 9600
    assert np.sum(s.level == 9) == 960
    for f in range(5):
        for g in ("loco", "upper", "dyn", "ground"):
            sel = (s.family_id == f) & (s.level == 9) & (s.motion_group == g)
            assert sel.sum() == 48
    groups = np.asarray(GROUPS, dtype=object)
    assert np.all(groups[s.clip_id] == s.motion_group)
    assert s.rand_seed.min() >= 0
    assert 0.0 <= s.start_fraction.min() and s.start_fraction.max() < 1.0
    # every clip of a group is used, roughly uniformly
    counts = np.bincount(s.clip_id, minlength=len(GROUPS))
    assert counts[:3].min() > 700 and counts[6:].min() > 1000


def test_compatibility_mask():
    allowed = np.ones((5, len(GROUPS)), bool)
    allowed[2, 6:] = False  # no ground clips on stairs
    s = episode_specs(0, 6, FAM, LEV, GROUPS, clip_allowed=allowed)
    stairs = s.family_id == 2
    assert not np.any(np.isin(s.clip_id[stairs], [6, 7]))
    assert set(s.motion_group[stairs].tolist()) == {"loco", "upper", "dyn"}
    allowed[3] = False
    with pytest.raises(ValueError, match="boxes"):
        episode_specs(0, 6, FAM, LEV, GROUPS, clip_allowed=allowed)


def test_counter_uniform_and_pick():
    u = counter_uniform(5, np.arange(20000), "friction")
    assert 0.0 <= u.min() and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 0.01
    assert not np.array_equal(u, counter_uniform(5, np.arange(20000), "push"))
    np.testing.assert_array_equal(counter_uniform(5, np.array([7, 3]), "friction"), u[[7, 3]])
    assert pick(np.array([0.0, 0.49, 0.999999]), 2).tolist() == [0, 0, 1]
    np.testing.assert_array_equal(
        episode_specs(0, 2, FAM, LEV, GROUPS).start_frames(np.array([100] * 8)),
        np.floor(episode_specs(0, 2, FAM, LEV, GROUPS).start_fraction * 100).astype(int),
    )


def test_tile_columns():
    s = episode_specs(2, 40, FAM, LEV, GROUPS)
    family_columns = {
        "flat": [0],
        "slopes": [1, 2],
        "stairs": [3, 4, 5],
        "boxes": [6, 7],
        "rough": [8, 9],
    }
    cols = s.tile_columns(family_columns)
    for f, allowed in family_columns.items():
        got = cols[s.family == f]
        assert set(got.tolist()) == set(allowed)  # every column used, no other
    np.testing.assert_array_equal(
        cols[s.family == "stairs"],
        np.asarray([3, 4, 5])[np.floor(s.tile_u[s.family == "stairs"] * 3).astype(int)],
    )
    with pytest.raises(ValueError, match="rough"):
        s.tile_columns({**family_columns, "rough": []})


def test_bad_inputs():
    with pytest.raises(ValueError):
        episode_specs(0, 0, FAM, LEV, GROUPS)
    with pytest.raises(ValueError):
        episode_specs(0, 2, ("flat", "flat"), LEV, GROUPS)
    with pytest.raises(ValueError):
        episode_specs(0, 2, FAM, LEV, [])


def test_start_frames_leave_the_horizon():
    specs = episode_specs(0, 40, FAM, LEV, GROUPS)
    frames = np.array([100] * 8)
    starts = specs.start_frames(frames, horizon_frames=60)
    assert starts.min() >= 0 and starts.max() <= 100 - 60 - 1
    assert len(set(starts.tolist())) > 20  # still spread over the room left
    with pytest.raises(ValueError, match="shorter than the 100-frame horizon"):
        specs.start_frames(frames, horizon_frames=100)
