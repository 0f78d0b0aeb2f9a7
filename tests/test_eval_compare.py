"""``python -m pgmt.eval.compare``: paired counts and the exact McNemar test on matched episodes."""

from __future__ import annotations

import copy
import math
from fractions import Fraction

import numpy as np
import pytest

from eval_synthetic import make_result
from pgmt.eval.compare import common_episodes, main, mcnemar_exact_p, paired_rows
from pgmt.eval.results import write_result


def test_exact_mcnemar_against_hand_values():
    # 1 : 9 of 10 discordant pairs: 2 * (C(10,0) + C(10,1)) / 2^10 = 22 / 1024
    assert mcnemar_exact_p(1, 9) == 22 / 1024
    assert mcnemar_exact_p(9, 1) == 22 / 1024  # two-sided: the order does not matter
    assert mcnemar_exact_p(0, 5) == 2 / 32
    assert mcnemar_exact_p(3, 3) == 1.0 and mcnemar_exact_p(0, 0) == 1.0
    assert mcnemar_exact_p(4, 5) == 1.0  # the most even split of 9: the tail doubles past 1
    # a large split against exact rational arithmetic
    n, k = 207, 67
    exact = 2 * sum(Fraction(math.comb(n, i)) for i in range(k + 1)) / 2**n
    assert mcnemar_exact_p(k, n - k) == pytest.approx(float(exact), rel=1e-12)
    with pytest.raises(ValueError, match=">= 0"):
        mcnemar_exact_p(-1, 3)


def test_paired_rows_add_up_per_group():
    a, b = make_result("a", 0.5, seed=1), make_result("b", 0.7, seed=2)
    rows = paired_rows(a, b, by="family")
    everything, per_family = rows[0], rows[1:]
    ca, cb = (np.asarray(r["episodes"]["completed"]) for r in (a, b))
    assert everything["episodes"] == len(ca)
    assert everything["a"] == ca.sum() and everything["b"] == cb.sum()
    assert everything["both"] + everything["only_a"] == everything["a"]
    assert everything["both"] + everything["only_b"] == everything["b"]
    assert everything["p"] == mcnemar_exact_p(everything["only_a"], everything["only_b"])
    assert [r["group"] for r in per_family] == ["flat", "slopes", "stairs", "boxes", "rough"]
    for key in ("episodes", "a", "b", "both", "only_a", "only_b"):
        assert sum(r[key] for r in per_family) == everything[key], key
    same = paired_rows(a, a)[0]  # a policy against itself: no discordant episode
    assert same["only_a"] == same["only_b"] == 0 and same["p"] == 1.0


def test_results_of_different_sizes_share_their_first_episodes():
    small, big = make_result("a", 0.5, seed=1, epc=4), make_result("b", 0.5, seed=2, epc=8)
    assert common_episodes(small, big) == len(small["episodes"]["completed"])
    other = copy.deepcopy(big)
    other["episodes"]["level"][3] += 1
    with pytest.raises(ValueError, match="episode 3 differs in level"):
        common_episodes(small, other)
    # where both record start frames, those must agree too (older results have none)
    other = copy.deepcopy(big)
    for r in (small, other):
        r["episodes"]["start_frame"] = list(range(len(r["episodes"]["completed"])))
    other["episodes"]["start_frame"][2] = -1
    with pytest.raises(ValueError, match="episode 2 differs in start_frame"):
        common_episodes(small, other)


def test_cli_prints_the_table_and_refuses_other_protocols(tmp_path, capsys):
    a, b = make_result("a", 0.5, seed=1), make_result("b", 0.7, seed=2)
    pa, pb = write_result(a, tmp_path / "a.json"), write_result(b, tmp_path / "b.json")
    assert main([str(pa), str(pb), "--by", "level"]) == 0
    out = capsys.readouterr().out
    assert f"{len(a['episodes']['completed'])} common episodes" in out
    assert "| level | episodes | A completed |" in out and "\n| 9 |" in out
    other = copy.deepcopy(b)
    other["episodes"]["clip"][0] = "not_the_same_clip"
    po = write_result(other, tmp_path / "other.json")
    assert main([str(pa), str(po)]) == 2
    assert "episode 0 differs in clip" in capsys.readouterr().err
