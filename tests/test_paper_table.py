"""The main table rebuilt from synthetic result files: numbers, quoted and missing rows."""

import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from eval_synthetic import EPC, LEVELS, write_results_dir
from pgmt.eval.results import quoted_result, read_results, write_result
from pgmt.paper import build
from pgmt.paper.manifest import load_manifest, parse_manifest
from pgmt.paper.table import render_latex, render_markdown, table_rows

ROOT = Path(__file__).resolve().parents[1]
MANIFEST = ROOT / "ablations" / "manifest.yaml"
SKILLS = {
    "pretrain": 0.5,
    "ours": 0.95,
    "cnn": 0.93,
    "fixed": 0.9,
    "2glimpse": 0.88,
    "aggregate_critic": 0.6,
}


@pytest.fixture(scope="module")
def results_dir(tmp_path_factory):
    return write_results_dir(tmp_path_factory.mktemp("paper"), SKILLS)


def _independent(row: str):
    """Outcomes regenerated from the synthetic generator's seeds, not read from any file."""
    from eval_synthetic import CLIP_GROUPS, FAMILIES, SEED, synthetic_metrics
    from pgmt.eval.protocol import episode_specs

    specs = episode_specs(SEED, EPC, FAMILIES, LEVELS, CLIP_GROUPS)
    j = list(SKILLS).index(row)
    m = synthetic_metrics(len(specs), SKILLS[row], np.random.default_rng(100 + j), specs.level)
    return specs, m


def _md_rows(text: str) -> dict[str, list[str]]:
    out = {}
    for line in text.splitlines():
        if line.startswith("| ") and not line.startswith("| Policy") and not line.startswith("| *"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            out[cells[0]] = cells[1:]
    return out


def test_markdown_numbers_match_synthetic_episodes(results_dir):
    man = load_manifest(MANIFEST)
    md = render_markdown(man, table_rows(man, read_results(results_dir)))
    rows = _md_rows(md)
    best = max(
        (r for r in SKILLS if r != "aggregate_critic"),
        key=lambda r: _independent(r)[1].completed.mean(),
    )
    for row in ("pretrain", "ours", "cnn", "fixed", "2glimpse"):
        specs, m = _independent(row)
        cells = rows[man.row(row).display]
        unbold = [c.strip("*") for c in cells]
        assert unbold[0] == f"{100 * m.completed.mean():.2f}"
        assert unbold[1] == f"{100 * m.completed[specs.level == 9].mean():.2f}"
        pooled = (m.body_pos_err_m * m.length_steps).sum() / m.length_steps.sum()
        assert unbold[2] == f"{pooled:.4f}"
        rmse = np.sqrt((m.joint_rmse_rad**2 * m.length_steps).sum() / m.length_steps.sum())
        assert unbold[4] == f"{rmse:.4f}"
        tp, fp, fn = m.contact_tp.sum(), m.contact_fp.sum(), m.contact_fn.sum()
        assert unbold[5] == f"{2 * tp / (2 * tp + fp + fn):.4f}"
        # stage-2 s/iter of eval_synthetic.write_metrics_jsonl: 4 + 0.01 i, i = 1..199
        assert unbold[6] == f"{np.mean(4.0 + 0.01 * np.arange(1, 200)):.2f}"
        assert unbold[8] == "4,096"
        assert cells[0].startswith("**") == (row == best)
    assert "PGMT-AggregateCritic" not in rows  # in_table: false
    # the VRAM column is torch's peak, not the card's: the notes say so beside the paper's
    assert "torch's allocated peak" in md and r"training\_cost.card\_mem\_gib" in md


def test_quoted_and_missing_rows(results_dir):
    man = load_manifest(MANIFEST)
    md = render_markdown(man, table_rows(man, read_results(results_dir)))
    rows = _md_rows(md)
    sonic = rows["SONIC v1.1 External † (quoted)"]
    assert sonic[:6] == ["25.09", "20.73", "0.1204", "36.42", "0.2650", "0.8232"]
    assert sonic[6:] == ["—", "—", "—"]
    assert rows[r"Perceptive BFM (paper-reported) \* (quoted)"] == ["55.10"] + ["—"] * 8
    for name in ("RGMT-Reimpl (missing)", "PGMT-NoHeight (missing)"):
        assert rows[name] == ["—"] * 9
    assert "Source: PGMT paper" in md and "luo2026sonic" in md
    tex = render_latex(man, table_rows(man, read_results(results_dir)))
    assert r"RGMT-Reimpl~\cite{ma2026robust} \textit{(missing)} & -- & --" in tex
    assert r"SONIC v1.1 External$^{\dagger}$~\cite{luo2026sonic} & 25.09" in tex
    assert len(re.findall(r"\\textbf\{\d", tex)) >= 6
    assert " 0.00 " not in md


def test_the_papers_numbers_stand_under_each_trained_row(results_dir):
    """A trained row's ``paper`` numbers: a quoted "(paper)" row right under its own result,
    footnoted, never bold (ours are ranked alone); refused on a quoted row, without a
    ``paper_source`` or with an unknown key."""
    man = load_manifest(MANIFEST)
    md = render_markdown(man, table_rows(man, read_results(results_dir)))
    names = [line.split(" | ")[0].lstrip("| ") for line in md.splitlines() if line.startswith("| ")]
    assert names[names.index("PGMT-Ours") + 1] == "PGMT-Ours (paper) ‡ (quoted)"
    rows = _md_rows(md)
    assert rows["PGMT-Ours (paper) ‡ (quoted)"] == [
        "87.81", "83.33", "0.0678", "18.14", "0.2299", "0.8217", "8.44", "29.23", "15,000"]  # fmt: skip
    assert rows["RGMT-Reimpl (paper) ‡ (quoted)"][0] == "46.68"  # a missing row keeps its quote
    assert not any("**" in c for c in rows["PGMT-Ours (paper) ‡ (quoted)"])
    assert "‡ (paper): the row above it as the paper publishes it" in md
    tex = render_latex(man, table_rows(man, read_results(results_dir)))
    assert r"PGMT-Ours (paper)$^{\ddagger}$ & 87.81 & 83.33" in tex
    data = yaml.safe_load(MANIFEST.read_text())
    data["rows"][2]["paper"] = {"completion_pct": 1.0}  # sonic_external: a quoted row
    with pytest.raises(ValueError, match="'paper' is for trained rows"):
        parse_manifest(data)
    data = yaml.safe_load(MANIFEST.read_text())
    del data["paper_source"]
    with pytest.raises(ValueError, match="paper_source"):
        parse_manifest(data)
    data = yaml.safe_load(MANIFEST.read_text())
    data["rows"][0]["paper"]["completion"] = 40.0
    with pytest.raises(ValueError, match="unknown values"):
        parse_manifest(data)


def test_quoted_numbers_rejected_for_trained_rows(tmp_path, results_dir):
    man = load_manifest(MANIFEST)
    results = read_results(results_dir)
    results["noheight"] = quoted_result("noheight", "somebody", {"completion_pct": 90.0})
    with pytest.raises(ValueError, match="quoted numbers are not allowed"):
        table_rows(man, results)
    data = yaml.safe_load(MANIFEST.read_text())
    for raw in data["rows"]:
        if raw["name"] == "ours":
            raw["values"] = {"completion_pct": 87.81}
            raw["source"] = "paper"
    with pytest.raises(ValueError, match="trained by this project"):
        parse_manifest(data)
    data = yaml.safe_load(MANIFEST.read_text())
    del data["rows"][2]["source"]
    with pytest.raises(ValueError, match="source"):
        parse_manifest(data)


def test_manifest_rows_and_configs():
    man = load_manifest(MANIFEST)
    trained = {r.name for r in man.rows if r.kind == "trained"}
    assert trained == {
        "pretrain",
        "ours",
        "noheight",
        "cnn",
        "2glimpse",
        "fixed",
        "aggregate_critic",
        "rgmt",
    }
    assert {r.name for r in man.rows if r.kind == "quoted"} == {"sonic_external", "perceptive_bfm"}
    for r in man.rows:
        if r.kind == "trained":
            assert r.config == f"+ablation={r.name}" and r.result == f"results/{r.name}.json"
    conf = ROOT / "conf" / "ablation"
    if not conf.is_dir():
        pytest.skip("conf/ablation not written yet")
    missing = [
        r.name for r in man.rows if r.kind == "trained" and not (conf / f"{r.name}.yaml").is_file()
    ]
    assert not missing, f"manifest rows without conf/ablation/<row>.yaml: {missing}"


def test_build_writes_every_artifact(tmp_path, results_dir):
    paths = build(results_dir, tmp_path / "build", MANIFEST)
    names = {p.name for p in paths}
    assert names == {
        "main_table.md",
        "main_table.tex",
        "main_table_notes.tex",
        "breakdowns.md",
        "fig_ablation.png",
        "fig_ablation.pdf",
        "fig_critic.png",
        "fig_critic.pdf",
        "fig_glimpses.png",
        "fig_glimpses.pdf",
    }
    for p in paths:
        assert p.stat().st_size > 500
    assert (tmp_path / "build" / "fig_ablation.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "build" / "fig_critic.pdf").read_bytes()[:5] == b"%PDF-"
    breakdown = (tmp_path / "build" / "breakdowns.md").read_text()
    specs, m = _independent("ours")
    stairs = specs.family == "stairs"
    assert f"{100 * m.completed[stairs].mean():.1f} [" in breakdown


def test_row_evaluated_under_other_protocol_is_flagged(tmp_path):
    from eval_synthetic import make_result

    d = tmp_path / "results"
    write_result(make_result("ours", 0.9, 1), d / "ours.json")
    write_result(make_result("cnn", 0.9, 2, epc=2), d / "cnn.json")
    man = load_manifest(MANIFEST)
    md = render_markdown(man, table_rows(man, read_results(d)))
    assert "different protocols" in md


def test_the_committed_table_is_rebuilt_from_the_committed_results(tmp_path):
    """``paper/build/`` is committed beside ``ablations/results/``: a result collected without
    ``paper/build.sh`` run again leaves the committed table stale, and this says so."""
    results = ROOT / "ablations" / "results"
    read_results(results)  # every committed result validates
    build(results, tmp_path, MANIFEST)
    for name in ("main_table.md", "main_table.tex", "main_table_notes.tex", "breakdowns.md"):
        committed = ROOT / "paper" / "build" / name
        assert committed.read_text() == (tmp_path / name).read_text(), (
            f"paper/build/{name} is not what ablations/results/ gives: run paper/build.sh"
        )
