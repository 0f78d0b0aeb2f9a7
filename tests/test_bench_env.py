"""`pgmt.bench.env`'s timing leaves the env step free of host syncs; `pgmt.bench.profile`."""

import pytest
import torch

from pgmt.bench import env as bench_env
from pgmt.hostsync import no_cuda_sync


def _timed_steps_without_syncs(device, backend, monkeypatch):
    """Run `time_env_and_raw` and check that no env step inside it synchronises: neither the
    bench's own `_sync` nor (on CUDA) any synchronising call. Returns its result."""
    motions = bench_env.bench_motions("synthetic", device)
    env, raw = bench_env.build_env_and_raw("pretrain", 8, backend, device, motions)
    syncs = []
    real_sync = bench_env._sync

    def counted_sync(device):
        syncs.append(device)
        real_sync(device)

    monkeypatch.setattr(bench_env, "_sync", counted_sync)
    step = env.step_and_maybe_reset
    steps = []

    def checked_step(td):
        before = len(syncs)
        with no_cuda_sync(env.device):
            out = step(td)
        assert len(syncs) == before, "the bench synchronised inside an env step"
        steps.append(1)
        return out

    env.step_and_maybe_reset = checked_step
    result = bench_env.time_env_and_raw(env, raw, steps=3, repeats=2, warmup=1, gain_scale=8.0)
    assert len(steps) == 1 + 2 * 3  # the warm-up block and two timed blocks went through it
    return result


def test_the_env_blocks_time_physics_without_syncing(monkeypatch):
    t = _timed_steps_without_syncs("cpu", "mujoco", monkeypatch)
    assert 0 < t["env_physics_s"] < t["env_s"]


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_the_env_blocks_time_physics_without_syncing_on_cuda(monkeypatch):
    t = _timed_steps_without_syncs("cuda", "mjwarp", monkeypatch)
    # CUDA events time the physics: within the block's synchronised wall time
    assert 0 < t["env_physics_s"] < t["env_s"]


def test_profile_counts_the_ops_of_each_step(tmp_path):
    import json

    from pgmt.bench.profile import format_profile, profile_steps

    x = torch.zeros(1000)

    def step():
        x.add_(1.0)
        x.mul_(0.5)
        x.mul_(2.0)

    trace = tmp_path / "trace.json"
    summary = profile_steps(step, 4, torch.device("cpu"), trace=trace)
    calls = {name: n for name, n, _ in summary["top"]}
    assert calls["aten::add_"] == 1.0 and calls["aten::mul_"] == 2.0
    assert summary["wall_ms_per_step"] > 0 and "device_busy_fraction" not in summary
    assert x[0] == 5.0  # the untimed first call and the four profiled ones all ran
    assert json.loads(trace.read_text())["traceEvents"]
    assert "| `aten::mul_` | 2.0 |" in format_profile(summary)


def test_env_bench_profile_option(capsys):
    import argparse
    import json

    parser = argparse.ArgumentParser()
    bench_env.add_arguments(parser)
    args = parser.parse_args(["--worlds", "2", "--steps", "2", "--repeats", "1", "--warmup", "1",
                              "--profile", "2", "--json"])  # fmt: skip
    capsys.readouterr()
    assert bench_env.run(args) == 0
    profiled = json.loads(capsys.readouterr().out)["profile"]
    assert profiled["steps"] == 2 and any(name.startswith("aten::") for name, *_ in profiled["top"])
    with pytest.raises(SystemExit, match="--trace needs --profile"):
        bench_env.run(parser.parse_args(["--trace", "t.json"]))


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_profile_sees_the_kernels_on_cuda():
    from pgmt.bench.profile import profile_steps

    x = torch.zeros(1 << 20, device="cuda")

    def step():
        for _ in range(3):
            x.mul_(1.0001)

    summary = profile_steps(step, 5, torch.device("cuda"))
    assert summary["kernels_per_step"] >= 3.0
    assert 0 < summary["device_busy_ms_per_step"] <= summary["wall_ms_per_step"] * 1.05
    assert 0 < summary["device_busy_fraction"] <= 1.05


def test_compiled_summary_counts_graphs_breaks_and_kernels():
    def f(x):
        return (x.sin() * 2).cos()

    def broken(x):
        y = x + 1
        torch._dynamo.graph_break()
        return y * 3

    before = bench_env.compiled_summary()
    x = torch.ones(8)
    torch.compile(f, backend="inductor")(x)
    one = bench_env.compiled_summary()
    assert one["graphs"] == before["graphs"] + 1
    assert one["graph_breaks"] == before["graph_breaks"]
    assert one["kernels"] == before["kernels"] + 1  # sin, mul and cos fused into one
    torch.compile(broken, backend="eager")(x)
    two = bench_env.compiled_summary()
    assert two["graph_breaks"] == one["graph_breaks"] + 1
    assert two["graphs"] == one["graphs"] + 2  # the two halves around the break
    assert two["kernels"] == one["kernels"]  # the eager backend generates none
