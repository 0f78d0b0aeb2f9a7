"""Result files: build, write, read, validation errors, collection from a run folder."""

import copy
import json

import numpy as np
import pytest
import yaml

from eval_synthetic import EPC, HORIZON_STEPS, make_result, write_metrics_jsonl
from pgmt.eval.results import (
    SCHEMA_VERSION,
    ResultFileError,
    collect,
    quoted_result,
    read_result,
    read_results,
    table_values,
    validate_result,
    write_result,
)


@pytest.fixture(scope="module")
def result():
    return make_result("ours", 0.9, seed=1)


def test_roundtrip_and_aggregates_match_episodes(tmp_path, result):
    path = write_result(result, tmp_path / "run" / "eval_result.json")
    back = read_result(path)
    assert back["schema_version"] == SCHEMA_VERSION
    ep = back["episodes"]
    n = 5 * 10 * EPC
    assert back["protocol"]["num_episodes"] == n and len(ep["completed"]) == n
    completed = np.asarray(ep["completed"])
    level = np.asarray(ep["level"])
    assert back["aggregates"]["overall"]["completion"] == pytest.approx(completed.mean())
    assert back["aggregates"]["l9"]["completion"] == pytest.approx(completed[level == 9].mean())
    steps = np.asarray(ep["length_steps"])
    pooled = (np.asarray(ep["body_pos_err_m"]) * steps).sum() / steps.sum()
    assert back["aggregates"]["overall"]["body_pos_err_m"] == pytest.approx(pooled)
    vals = table_values(back)
    assert vals["completion_pct"] == pytest.approx(100 * completed.mean())
    assert vals["s_per_iteration"] is None  # not collected yet: missing, not 0


def test_validation_errors(result):
    bad = copy.deepcopy(result)
    bad["schema_version"] = 99
    with pytest.raises(ResultFileError, match="schema_version"):
        validate_result(bad)
    bad = copy.deepcopy(result)
    del bad["protocol"]["horizon_s"]
    with pytest.raises(ResultFileError, match="horizon_s"):
        validate_result(bad)
    bad = copy.deepcopy(result)
    bad["episodes"]["clip"] = bad["episodes"]["clip"][:-1]
    with pytest.raises(ResultFileError, match="clip"):
        validate_result(bad)
    bad = copy.deepcopy(result)
    bad["aggregates"]["overall"]["completion"] = 0.999  # a hand-edited number
    with pytest.raises(ResultFileError, match="disagrees"):
        validate_result(bad)
    bad = copy.deepcopy(result)
    i = bad["episodes"]["completed"].index(False)
    bad["episodes"]["completed"][i] = True
    with pytest.raises(ResultFileError, match="completed"):
        validate_result(bad)
    bad = copy.deepcopy(result)
    bad["kind"] = "quoted"
    bad["source"] = "x"
    bad["values"] = {}
    with pytest.raises(ResultFileError, match="episodes"):
        validate_result(bad)


def test_what_ended_each_episode_is_recorded_and_counted(result):
    """``ended_by`` names the failure tests behind each early end ("" for the others); each
    aggregate block counts them; a file where it disagrees with ``terminated_early`` is refused."""
    ep = result["episodes"]
    term = np.asarray(ep["terminated_early"])
    ended = np.asarray(ep["ended_by"], dtype=object)
    steps = np.asarray(ep["length_steps"])
    assert set(ended[~term]) == {""}
    # eval_synthetic: even-length failures end by anchor height, odd ones by orientation
    assert (ended[term & (steps % 2 == 0)] == "anchor_height").all()
    assert (ended[term & (steps % 2 == 1)] == "anchor_ori").all()
    counts = result["aggregates"]["overall"]["ended_by"]
    assert counts == {"anchor_height": int((term & (steps % 2 == 0)).sum()),
                      "anchor_ori": int((term & (steps % 2 == 1)).sum()),
                      "ee_height": 0, "nonfinite": 0}  # fmt: skip
    l9 = np.asarray(ep["level"]) == 9
    assert sum(result["aggregates"]["l9"]["ended_by"].values()) == int((term & l9).sum())
    for i, value in ((int(np.flatnonzero(~term)[0]), "ee_height"),
                     (int(np.flatnonzero(term)[0]), ""), (int(np.flatnonzero(term)[0]), "slip")):  # fmt: skip
        bad = copy.deepcopy(result)
        bad["episodes"]["ended_by"][i] = value
        with pytest.raises(ResultFileError, match=rf"episode {i} ended_by="):
            validate_result(bad)
    old = copy.deepcopy(result)  # a file from before the column still reads
    del old["episodes"]["ended_by"]
    validate_result(old)


def test_episodes_whose_physics_lost_contacts_are_counted(tmp_path, result):
    """``sim_overflow`` marks the episodes the simulator's buffers could not hold; each block
    counts its own, a non-bool value is refused, and a file from before the column reads."""
    ep = result["episodes"]
    lost = np.asarray(ep["sim_overflow"], dtype=bool)
    assert 0 < lost.sum() < lost.size  # eval_synthetic marks ~5%
    assert result["aggregates"]["overall"]["sim_overflow_episodes"] == int(lost.sum())
    l9 = np.asarray(ep["level"]) == 9
    assert result["aggregates"]["l9"]["sim_overflow_episodes"] == int((lost & l9).sum())
    back = read_result(write_result(result, tmp_path / "eval_result.json"))
    assert back["episodes"]["sim_overflow"] == ep["sim_overflow"]
    bad = copy.deepcopy(result)
    bad["episodes"]["sim_overflow"][0] = 1
    with pytest.raises(ResultFileError, match=r"sim_overflow\[0\] = 1 is not bool"):
        validate_result(bad)
    old = copy.deepcopy(result)
    del old["episodes"]["sim_overflow"]
    validate_result(old)


def test_non_finite_errors_rejected():
    import dataclasses

    from eval_synthetic import CLIP_GROUPS, CLIP_NAMES, FAMILIES, LEVELS, SEED, synthetic_metrics
    from pgmt.eval.protocol import episode_specs
    from pgmt.eval.results import build_result, concat_episode_metrics

    specs = episode_specs(SEED, 1, FAMILIES, LEVELS, CLIP_GROUPS)
    m = synthetic_metrics(len(specs), 0.5, np.random.default_rng(0), specs.level)
    halves = [
        dataclasses.replace(m, **{f: getattr(m, f)[sl] for f in m.__dataclass_fields__})
        for sl in (slice(0, 20), slice(20, None))
    ]
    joined = concat_episode_metrics(halves)
    np.testing.assert_array_equal(joined.completed, m.completed)
    pos = m.body_pos_err_m.copy()
    pos[3] = np.nan
    with pytest.raises(ValueError, match=r"episodes \[3\]"):
        build_result(
            "x",
            "ck",
            {},
            specs,
            dataclasses.replace(m, body_pos_err_m=pos),
            CLIP_NAMES,
            SEED,
            1,
            1.0,
            50,
        )


def test_quoted_result():
    q = quoted_result("sonic_external", "a paper", {"completion_pct": 25.09, "l9_pct": None})
    assert table_values(q)["completion_pct"] == 25.09 and table_values(q)["contact_f1"] is None
    with pytest.raises(ResultFileError, match="unknown"):
        quoted_result("x", "a paper", {"completion": 1.0})


def test_collect_adds_cost_and_curves(tmp_path, result):
    run = tmp_path / "run"
    write_result(result, run / "eval_result.json")
    rows = write_metrics_jsonl(run / "metrics.jsonl", 5, 7, 380.0, seed=0)
    path = collect(run, tmp_path / "results")
    assert path == tmp_path / "results" / "ours.json"
    got = read_result(path)
    stage2 = [r for r in rows if r["stage"] == "stage2"]
    cost = got["training_cost"]
    assert cost["stage"] == "stage2" and cost["iterations"] == 7
    assert cost["s_per_iteration"] == pytest.approx(
        np.mean([r["perf/s_per_iteration"] for r in stage2[1:]])
    )
    assert cost["peak_gpu_mem_gib"] == pytest.approx(
        max(r["perf/peak_gpu_mem_gib"] for r in stage2)
    )
    assert cost["envs_per_gpu"] == 4096 and cost["world_size"] == 2
    curves = got["training_curves"]
    assert curves["stage"] == ["stage1"] * 5 + ["stage2"] * 7
    assert curves["episode/length_mean"] == [r["episode/length_mean"] for r in rows]
    assert list(read_results(tmp_path / "results")) == ["ours"]


def test_collect_reads_run_folder_config_and_seeds(tmp_path, result):
    """Cost falls back to the run folder's config.yaml / seeds.json (pgmt.rl.rundir files)."""
    bare = copy.deepcopy(result)
    bare["config"] = {"note": "no num_envs here"}
    s1, s2 = tmp_path / "stage1", tmp_path / "stage2"
    s1.mkdir()
    s2.mkdir()
    write_metrics_jsonl(s1 / "metrics.jsonl", 3, 0, 1.0, seed=0)
    write_metrics_jsonl(s2 / "metrics.jsonl", 0, 4, 1.0, seed=1)
    (s2 / "config.yaml").write_text(yaml.safe_dump({"env": {"num_envs": 512}}))
    (s2 / "seeds.json").write_text(json.dumps({"seed": 0, "world_size": 4}))
    write_result(bare, s2 / "eval_result.json")
    got = read_result(
        collect(s2, tmp_path / "results", [s1 / "metrics.jsonl", s2 / "metrics.jsonl"])
    )
    assert got["training_cost"]["envs_per_gpu"] == 512 and got["training_cost"]["world_size"] == 4
    assert got["training_curves"]["stage"] == ["stage1"] * 3 + ["stage2"] * 4


def test_read_results_checks_file_name(tmp_path, result):
    write_result(result, tmp_path / "wrong.json")
    with pytest.raises(ResultFileError, match="file name"):
        read_results(tmp_path)


def test_a_variant_of_a_row_is_collected_beside_the_row(tmp_path, result):
    """A run of a row with other learning-relevant values (a sweep's job) gets its own file,
    named by its overrides; the row's own file stays the row's."""
    write_result(result, tmp_path / "run" / "eval_result.json")
    plain = collect(tmp_path / "run", tmp_path / "results")
    swept = collect(tmp_path / "run", tmp_path / "results", variant="model.terrain.num_glimpses=2")
    odd = collect(tmp_path / "run", tmp_path / "results", variant="model.terrain=cnn,x=[8, 16]")
    assert plain.name == "ours.json" and swept.name == "ours@model.terrain.num_glimpses=2.json"
    assert odd.name == "ours@model.terrain=cnn,x=_8,_16_.json"  # brackets, spaces: "_"
    got = read_results(tmp_path / "results")
    assert sorted(got) == ["ours", "ours@model.terrain.num_glimpses=2",
                           "ours@model.terrain=cnn,x=_8,_16_"]  # fmt: skip
    assert got["ours"].get("variant") is None and got["ours"]["row"] == "ours"
    assert got["ours@model.terrain.num_glimpses=2"]["variant"] == "model.terrain.num_glimpses=2"
    swept.rename(tmp_path / "results" / "ours.json")  # a variant passed off as the row
    with pytest.raises(ResultFileError, match=r"expected ours@model.terrain.num_glimpses=2\.json"):
        read_results(tmp_path / "results")


def test_bad_json(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("{not json")
    with pytest.raises(ResultFileError, match="JSON"):
        read_result(p)
    p.write_text(json.dumps({"schema_version": SCHEMA_VERSION}))
    with pytest.raises(ResultFileError, match="row"):
        read_result(p)


def test_horizon_consistency():
    assert HORIZON_STEPS == make_result("x", 0.5, 0, epc=1)["protocol"]["horizon_steps"]
