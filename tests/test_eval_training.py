"""Training cost and curves from metrics.jsonl rows."""

import json

import pytest

from pgmt.eval.training import (
    find_key,
    global_iteration_axis,
    read_metrics_jsonl,
    training_cost,
    training_curves,
)


def test_cost_uses_last_stage_and_skips_warmup():
    rows = [
        {
            "iteration": 0,
            "stage": "stage1",
            "perf/s_per_iteration": 9.0,
            "perf/peak_gpu_mem_gib": 5.0,
        },
        {
            "iteration": 1,
            "stage": "stage1",
            "perf/s_per_iteration": 1.0,
            "perf/peak_gpu_mem_gib": 6.0,
        },
        {
            "iteration": 0,
            "stage": "stage2",
            "perf/s_per_iteration": 30.0,
            "perf/peak_gpu_mem_gib": 7.0,
        },
        {
            "iteration": 1,
            "stage": "stage2",
            "perf/s_per_iteration": 4.0,
            "perf/peak_gpu_mem_gib": 9.0,
            "perf/card_mem_gib": 13.5,
        },
        {
            "iteration": 2,
            "stage": "stage2",
            "perf/s_per_iteration": 6.0,
            "perf/peak_gpu_mem_gib": 8.0,
            "perf/card_mem_gib": 14.0,  # the card holds its most after torch's peak
        },
    ]
    cost = training_cost(rows, {"env": {"num_envs": 1024}})
    assert cost == {
        "stage": "stage2",
        "iterations": 3,
        "s_per_iteration": 5.0,
        "peak_gpu_mem_gib": 9.0,
        "card_mem_gib": 14.0,
        "envs_per_gpu": 1024,
        "world_size": 1,
        "gpu_minutes": pytest.approx((30.0 + 4.0 + 6.0) / 60),  # the warm-up iteration ran too
        "cards": None,  # no devices.jsonl: a run from before it
    }
    assert training_cost(rows, {}, stage="stage1")["s_per_iteration"] == 1.0
    assert training_cost(rows, {}, stage="stage1")["card_mem_gib"] is None  # not logged then
    assert training_cost(rows, {}, world_size=4)["gpu_minutes"] == pytest.approx(4 * 40 / 60)


def test_cards_count_the_iterations_each_device_trained():
    """A run started on one card and resumed on another twice; the second resume re-trains
    from iteration 4 (a lost call's iterations 4-5 came back from nowhere)."""
    rows = [{"iteration": i, "stage": "stage1", "perf/s_per_iteration": 1.0} for i in range(1, 8)]
    devices = [{"from_iteration": 1, "device": "NVIDIA H200"},
               {"from_iteration": 4, "device": "NVIDIA H100 80GB HBM3"},
               {"from_iteration": 4, "device": "cpu"}]  # fmt: skip
    cost = training_cost(rows, {}, devices=devices)
    assert cost["cards"] == {"NVIDIA H200": 3, "cpu": 4}
    late = [{"from_iteration": 3, "device": "cpu"}]  # iterations 1-2 unrecorded
    assert training_cost(rows, {}, devices=late)["cards"] == {"unknown": 2, "cpu": 5}


def test_missing_values_are_none_not_zero():
    cost = training_cost([{"iteration": 0, "stage": 1}], {})
    assert cost["s_per_iteration"] is None and cost["peak_gpu_mem_gib"] is None
    assert cost["envs_per_gpu"] is None
    cpu = [{"iteration": 1, "stage": "stage1", "perf/peak_gpu_mem_gib": 0.0}]
    assert training_cost(cpu, {})["peak_gpu_mem_gib"] is None  # CPU run: not measured


def test_find_key_conflict():
    assert find_key({"a": {"num_envs": 8}, "b": [{"num_envs": 8}]}, "num_envs") == 8
    with pytest.raises(ValueError, match="conflicting"):
        find_key({"a": {"num_envs": 8}, "b": {"num_envs": 4}}, "num_envs")


def test_curves_and_axis(tmp_path):
    p = tmp_path / "metrics.jsonl"
    rows = [{"iteration": i, "stage": 1, "episode/length_mean": float(i)} for i in range(3)]
    rows += [{"iteration": i, "stage": 2, "episode/timeout_rate": 0.5} for i in range(2)]
    p.write_text("\n".join(json.dumps(r) for r in rows) + "\n\n")
    got = training_curves(read_metrics_jsonl(p))
    assert got["episode/length_mean"] == [0.0, 1.0, 2.0, None, None]
    assert got["episode/timeout_rate"] == [None, None, None, 0.5, 0.5]
    assert global_iteration_axis(got["iteration"], got["stage"]) == [0, 1, 2, 3, 4]
    # a stage 2 that continues the count is kept as logged
    assert global_iteration_axis([0, 1, 5, 6], [1, 1, 2, 2]) == [0, 1, 5, 6]
    p.write_text("[1, 2]\n")
    with pytest.raises(ValueError, match="object"):
        read_metrics_jsonl(p)
