"""`pgmt.bench.opcount`: ops counted by hand, their attribution, the env's segments, the CLI."""

from pathlib import Path

import pytest
import torch

from pgmt.bench import env as bench_env
from pgmt.bench.opcount import OpCounter, count_env_ops, count_ops, format_op_count

HERE = str(Path(__file__).parent)


def _three_ops(x: torch.Tensor) -> torch.Tensor:
    y = x + 1  # 1
    y.mul_(2)  # 2
    z = y.view(2, -1)[:, :2].unsqueeze(0)  # views: none
    torch.empty(5)  # an allocation: none
    return z.exp()  # 3


def _helper(x: torch.Tensor) -> torch.Tensor:
    return x.neg()  # 1, issued here rather than by the caller


def _step_of(x: torch.Tensor):
    def step() -> None:
        _three_ops(x)
        _helper(x)

    return step


def test_counts_kernel_ops_only_by_their_innermost_source():
    counter = OpCounter(root=HERE)
    out = count_ops(_step_of(torch.ones(2, 3)), steps=4, counter=counter)
    assert out["ops_per_step"] == 4.0
    assert out["by_source"] == {"test_bench_opcount._three_ops": 3.0,
                                "test_bench_opcount._helper": 1.0}  # fmt: skip
    assert out["by_segment"] == {"other": 4.0}
    with pytest.raises(ValueError, match="steps=0"):
        count_ops(_step_of(torch.ones(1)), steps=0, counter=counter)


class _Thing:
    def inner(self, x):
        return x + 1

    def outer(self, x):
        return self.inner(x * 2) - 3


def test_labelled_methods_nest_and_are_restored():
    thing, counter, x = _Thing(), OpCounter(root=HERE), torch.ones(3)
    with counter.labelled(thing, (("outer", "outer"), ("outer/inner", "inner"), ("no", "none"))):
        out = count_ops(lambda: (thing.outer(x), torch.ones(1)), steps=2, counter=counter)
        assert "outer" in vars(thing)
    # mul and sub in outer, add in inner, torch.ones's fill outside; the missing method skipped
    assert out["by_segment"] == {"outer": 2.0, "outer/inner": 1.0, "other": 1.0}
    assert vars(thing) == {}  # the class's methods again
    assert thing.outer(torch.zeros(1)).item() == -2.0


def test_sync_free_env_counts_its_segments(capsys):
    motions = bench_env.bench_motions("synthetic", "cpu")
    env, _ = bench_env.build_env_and_raw("pretrain", 4, "mujoco", "cpu", motions)
    index_path = count_env_ops(env, steps=2)
    env.sync_free = True
    sync_free = count_env_ops(env, steps=2)
    segments = sync_free["by_segment"]
    # the labels only sort the ops: a plain count of the same steps finds as many
    step = bench_env.zero_action_stepper(env)
    step()
    plain = count_ops(step, steps=2, counter=OpCounter())
    assert plain["ops_per_step"] == sync_free["ops_per_step"] > 0
    assert plain["by_segment"] == {"other": sync_free["ops_per_step"]}
    # the masked step starts (and discards) episodes for every env on every step
    assert {"pre", "post", "observe", "post/start_episodes"} <= set(segments)
    assert segments["post/start_episodes"] > 0
    assert "post" not in index_path["by_segment"]  # the index path has no segments
    assert "_segment_post" not in vars(env) and "step" not in vars(env.sim)
    text = format_op_count(sync_free, top=3)
    assert text.startswith(f"ops per step: {sync_free['ops_per_step']:,.1f} (over 2 steps)")
    assert text.count("| `") == 3


def test_compiled_env_counts_its_parts_eagerly_under_their_labels():
    from torch._dynamo.utils import counters

    motions = bench_env.bench_motions("synthetic", "cpu")
    eager, _ = bench_env.build_env_and_raw("pretrain", 4, "mujoco", "cpu", motions)
    compiled, _ = bench_env.build_env_and_raw("pretrain", 4, "mujoco", "cpu", motions,
                                              compile_=True)  # fmt: skip
    for env in (eager, compiled):
        env.sync_free = True
    graphs = counters["stats"]["unique_graphs"]
    plain = count_env_ops(eager, steps=2)
    parts = count_env_ops(compiled, steps=2)
    assert counters["stats"]["unique_graphs"] == graphs  # nothing was compiled for the count
    assert compiled._compiled is None  # restored
    inside = {k: v for k, v in parts["by_segment"].items() if k.startswith("compiled:")}
    assert set(inside) == {f"compiled:{n}" for n in compiled._part_functions()}
    assert not any(k.startswith("compiled:") for k in plain["by_segment"])
    # the same step's ops, sorted otherwise: the compiled path splits `pre` and reads the sim
    # into one `Readouts` per part, a few ops apart from the eager path
    assert parts["ops_per_step"] == pytest.approx(plain["ops_per_step"], rel=0.05)
    outside = parts["ops_per_step"] - sum(inside.values())
    assert 0 < outside < 0.2 * parts["ops_per_step"]
    assert sum(parts["by_source_outside_compiled"].values()) == pytest.approx(outside)
    assert "by_source_outside_compiled" not in plain
    assert "| issued outside the compiled parts |" in format_op_count(parts)


def test_env_bench_count_ops_option(capsys):
    args = ["--worlds", "4", "--steps", "2", "--repeats", "1", "--warmup", "1"]
    parser = _parser()
    assert bench_env.run(parser.parse_args([*args, "--count-ops", "2", "--sync-free"])) == 0
    out = capsys.readouterr().out
    assert "sync_free                True" in out
    assert "torch ops of the env step" in out and "| post/start_episodes |" in out
    with pytest.raises(SystemExit, match="--no-cuda-graphs"):
        bench_env.run(parser.parse_args([*args, "--count-ops", "2", "--device", "cuda"]))
    with pytest.raises(SystemExit, match="--count-ops=-1"):
        bench_env.run(parser.parse_args([*args, "--count-ops", "-1"]))


def _parser():
    import argparse

    parser = argparse.ArgumentParser()
    bench_env.add_arguments(parser)
    return parser
