"""`combine_rank_stats`: the ranks' env statistics as one record."""

import math

import pytest

from pgmt.rl.episodes import combine_rank_stats


def test_episode_figures_are_weighted_by_episodes_and_counts_summed():
    # by hand: (10 x 100 + 30 x 200) / 40 = 175; failure (10 x 0.5 + 30 x 0.1) / 40 = 0.2
    a = {"episode/count": 10.0, "episode/length_mean": 100.0, "episode/failure_rate": 0.5,
         "curriculum/terrain_level_mean": 1.0}  # fmt: skip
    b = {"episode/count": 30.0, "episode/length_mean": 200.0, "episode/failure_rate": 0.1,
         "curriculum/terrain_level_mean": 4.0}  # fmt: skip
    out = combine_rank_stats([a, b])
    assert out["episode/count"] == 40.0
    assert out["episode/length_mean"] == pytest.approx(175.0, rel=1e-15)
    assert out["episode/failure_rate"] == pytest.approx(0.2, rel=1e-15)
    assert out["curriculum/terrain_level_mean"] == 2.5  # per env: the mean over ranks


def test_a_rank_without_episodes_does_not_blank_the_others():
    a = {"episode/count": 0.0, "episode/length_mean": math.nan, "curriculum/x": 1.0}
    b = {"episode/count": 3.0, "episode/length_mean": 12.0, "curriculum/x": 3.0}
    assert combine_rank_stats([a, b]) == {
        "episode/count": 3.0,
        "episode/length_mean": 12.0,
        "curriculum/x": 2.0,
    }
    none = combine_rank_stats([a, a])
    assert none["episode/count"] == 0.0 and math.isnan(none["episode/length_mean"])


def test_without_a_count_everything_is_the_mean_over_ranks():
    out = combine_rank_stats([{"episode/reach_rate": 0.2}, {"episode/reach_rate": 0.6}])
    assert out == {"episode/reach_rate": pytest.approx(0.4)}
    with pytest.raises(ValueError, match="different statistics"):
        combine_rank_stats([{"episode/count": 1.0}, {"episode/x": 1.0}])
