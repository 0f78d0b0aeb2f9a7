"""Figure data (EMA, L9 breakdowns, matched differences) and the CLI."""

from pathlib import Path

import numpy as np
import pytest

from eval_synthetic import make_result, write_results_dir
from pgmt.eval.stats import wilson_interval
from pgmt.paper.__main__ import main
from pgmt.paper.figures import causal_ema, l9_by_family, matched_difference


def test_ema_hand_values_gaps_and_restart():
    got = causal_ema([1.0, 3.0, None, 5.0, 10.0], 0.5, starts=[4])
    np.testing.assert_allclose(got, [1.0, 2.0, 2.0, 3.5, 10.0])
    assert np.isnan(causal_ema([None, 2.0], 0.1)[0])
    with pytest.raises(ValueError):
        causal_ema([1.0], 0.0)


def test_ema_is_causal():
    rng = np.random.default_rng(0)
    x = rng.normal(size=200)
    base = causal_ema(x.tolist(), 0.05, starts=[120])
    for i in (0, 57, 119, 120, 199):
        y = x.copy()
        y[i:] = rng.normal(size=200 - i) * 100  # change the present and the future
        other = causal_ema(y.tolist(), 0.05, starts=[120])
        np.testing.assert_array_equal(other[:i], base[:i])
        assert other[i] != base[i]


def test_l9_by_family_and_difference():
    ours = make_result("ours", 0.9, 1)
    cnn = make_result("cnn", 0.7, 2)
    ep = ours["episodes"]
    fam, lvl, comp = (np.asarray(ep[k]) for k in ("family", "level", "completed"))
    stats = l9_by_family(ours)
    sel = (fam == "stairs") & (lvl == 9)
    k, n = int(comp[sel].sum()), int(sel.sum())
    assert stats["stairs"] == pytest.approx((k / n, *wilson_interval(k, n), n))
    assert stats["all"][3] == int((lvl == 9).sum())
    comp2 = np.asarray(cnn["episodes"]["completed"])
    diff, n = matched_difference(cnn, ours, lambda e: e["level"] == 3)
    assert n == int((lvl == 3).sum())
    assert diff == pytest.approx(100 * (comp2[lvl == 3].mean() - comp[lvl == 3].mean()))
    with pytest.raises(ValueError, match="different episodes"):
        matched_difference(make_result("x", 0.5, 3, epc=2), ours, lambda e: e["level"] == 0)


def test_cli(tmp_path, capsys):
    d = write_results_dir(tmp_path, {"ours": 0.9, "aggregate_critic": 0.5})
    manifest = str(Path(__file__).resolve().parents[1] / "ablations" / "manifest.yaml")
    args = ["--results", str(d), "--out", str(tmp_path / "out"), "--manifest", manifest]
    assert main([*args, "--max-iteration", "250"]) == 0
    out = capsys.readouterr().out
    assert "fig_critic.png" in out and (tmp_path / "out" / "fig_ablation.pdf").is_file()
