"""``python -m pgmt.bench scale``: the table it prints on the CPU, OOM rows and the targets."""

from __future__ import annotations

import argparse
import json

import pytest
import torch

from pgmt.bench import scale
from pgmt.bench.__main__ import main
from pgmt.bench.sim import machine_name

CPU_COMMAND = ["--device", "cpu", "--backend", "mujoco", "--worlds", "4", "--scenes",
               "flat,terrain", "--steps", "3", "--ppo-iters", "1"]  # fmt: skip


def _args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    scale.add_arguments(parser)
    return parser.parse_args(argv)


def _table(text: str) -> tuple[list[str], list[list[str]]]:
    """Heading and body rows of the one markdown table in ``text``."""
    lines = [ln for ln in text.splitlines() if ln.startswith("|")]
    cells = [[c.strip() for c in ln.strip("|").split("|")] for ln in lines]
    assert set(cells[1]) == {"---"}
    return cells[0], cells[2:]


def _number(cell: str) -> float:
    return float(cell.replace(",", ""))


@pytest.mark.slow
def test_cpu_table(tmp_path, capsys):
    out_file = tmp_path / "scale.md"
    assert main(["scale", *CPU_COMMAND, "--json", "--out", str(out_file)]) == 0
    text = capsys.readouterr().out
    report = text[: text.index("\n{")]  # the JSON lines follow the markdown
    assert machine_name("cpu") in report.splitlines()[0]
    assert "Command: `python -m pgmt.bench scale " + " ".join(CPU_COMMAND) in report
    assert "process CPU time" in report and "recovery pool built once" in report
    head, body = _table(report)
    col = {name: i for i, name in enumerate(head)}
    assert [(r[col["scene"]], r[col["N"]]) for r in body] == [("flat", "4"), ("terrain", "4")]
    for r in body:
        raw, env = (
            _number(r[col["raw physics env-steps/s"]]),
            _number(r[col["TrackingEnv env-steps/s"]]),
        )
        s_iter = _number(r[col["PPO s/iter"]])
        ppo = _number(r[col["PPO env-steps/s"]])
        assert min(raw, env, s_iter, ppo) > 0
        # env/raw time per step = raw throughput / env throughput, from the printed figures
        assert _number(r[col["env/raw time"]]) == pytest.approx(raw / env, rel=2e-3, abs=2e-3)
        # the env does more than its own physics and read-outs
        assert _number(r[col["env/own physics time"]]) > 1.0
        assert ppo == pytest.approx(4 * 24 / s_iter, rel=5e-3, abs=1.0)
        collect, learn = _number(r[col["of which collect s"]]), _number(r[col["GAE + update s"]])
        assert collect > 0 and learn > 0 and collect + learn <= s_iter + 2e-3  # printed to 1 ms
        memory = ("torch peak GiB", "of which timed iterations GiB", "torch reserved GiB",
                  "warp pool GiB", "device before GiB", "device used GiB")  # fmt: skip
        for name in memory:
            assert r[col[name]] == "not run"  # no GPU memory on the CPU
    rows = [json.loads(ln) for ln in text.splitlines() if ln.startswith("{")]
    assert [(r["scene"], r["stage"]) for r in rows] == [("flat", "pretrain"), ("terrain", "inject")]
    for r, printed in zip(rows, body, strict=True):
        assert f"{r['raw_env_steps_per_s']:,.0f}" == printed[col["raw physics env-steps/s"]]
        assert r["env_raw_ratio"] == pytest.approx(
            r["raw_env_steps_per_s"] / r["env_env_steps_per_s"], rel=1e-9
        )
        assert r["ppo_learn_s"] == pytest.approx(r["ppo_advantage_s"] + r["ppo_update_s"])
        assert f"{r['env_wrapped_ratio']:.3f}" == printed[col["env/own physics time"]]
        assert r["env_wrapped_ratio"] < r["env_overhead_ratio"]  # read-outs in the denominator
    # no 8192 / 15,360 rows were measured: every target says so instead of a figure
    targets = report[report.index("Targets") :].splitlines()[1:]
    assert len(targets) == 5 and all(t.endswith(": not run") for t in targets)
    assert out_file.read_text().strip() == report.strip()


@pytest.mark.slow
def test_oom_cell_is_reported_and_the_rest_measured(monkeypatch, capsys):
    calls = []
    for name in ("measure_physics", "measure_ppo"):
        real = getattr(scale, name)

        def failing(ctx, scene, n, real=real):
            calls.append((real.__name__, n))
            if n == 2:
                raise torch.cuda.OutOfMemoryError("CUDA out of memory. Tried to allocate 2 GiB")
            return real(ctx, scene, n)

        failing.__name__ = name
        monkeypatch.setattr(scale, name, failing)
    args = _args(["--device", "cpu", "--backend", "mujoco", "--scenes", "flat", "--worlds", "2,3",
                  "--steps", "2", "--repeats", "1", "--warmup", "1", "--ppo-iters", "1",
                  "--steps-per-env", "4", "--recovery", "off"])  # fmt: skip
    assert scale.run(args) == 0
    assert sorted(calls) == [("measure_physics", 2), ("measure_physics", 3),
                             ("measure_ppo", 2), ("measure_ppo", 3)]  # fmt: skip
    head, body = _table(capsys.readouterr().out)
    col = {name: i for i, name in enumerate(head)}
    oom, ok = body
    assert oom[col["N"]] == "2" and ok[col["N"]] == "3"
    measured = ["raw physics env-steps/s", "TrackingEnv env-steps/s", "env/raw time",
                "env/own physics time", "PPO env-steps/s", "PPO s/iter"]  # fmt: skip
    assert [oom[col[c]] for c in measured] == ["OOM"] * 6
    assert all(_number(ok[col[c]]) > 0 for c in measured)


def test_targets_block_met_and_missed():
    def row(scene, n, **values):
        r = {"scene": scene, "worlds": n}
        r.update(dict.fromkeys(scale.PHYSICS_KEYS + scale.PPO_KEYS + scale.MEMORY_KEYS, "not run"))
        return {**r, **values}

    rows = [
        row(
            "flat", 8192, env_raw_ratio=1.30, env_wrapped_ratio=1.10, env_env_steps_per_s=240_000.0
        ),
        row("terrain", 8192, env_wrapped_ratio=1.25),  # fmt: skip
        row(
            "terrain",
            15360,
            ppo_s_per_iteration=2.5,
            torch_peak_gib=9.0,
            torch_timed_peak_gib=6.5,
            torch_reserved_gib=11.0,
            warp_pool_gib=4.0,
            device_before_gib=0.75,
            device_used_gib=16.5,
        ),  # fmt: skip
    ]
    lines = scale.targets_block(rows).splitlines()
    assert lines[1].endswith(
        "(flat): 1.100x: met (limit 1.150x) [against the raw side's standing robots: 1.300x]"
    )
    assert lines[2].endswith("(terrain): 1.250x: missed by 0.100x (limit 1.150x)")
    assert lines[3].endswith(": 240,000: missed by 10,000 (limit 250,000)")
    assert lines[4].endswith(": 2.500 s: met (limit 3.000 s)")
    assert "16.50 GiB: missed by 1.50 GiB (limit 15.00 GiB)" in lines[5]
    assert (
        "torch 9.00 GiB, torch in the timed iterations 6.50 GiB, torch reserved 11.00 GiB, "
        "warp 4.00 GiB, before the part 0.75 GiB" in lines[5]
    )
    rows[2]["ppo_s_per_iteration"] = "OOM"
    assert scale.targets_block(rows).splitlines()[4].endswith(": OOM")


def test_plan_and_arguments():
    args = _args(
        ["--worlds", "8192,1024", "--scenes", "terrain,flat", "--ppo-worlds", "15360,flat:8192"]
    )
    assert scale.plan(args, "cpu") == [
        ("terrain", 1024, True), ("terrain", 8192, True), ("terrain", 15360, False),
        ("flat", 1024, True), ("flat", 8192, True),
    ]  # fmt: skip
    default = _args(["--scenes", "flat,terrain"])
    on_gpu = scale.plan(default, "cuda:0")  # the device of a built context names its index
    assert [c for c in on_gpu if not c[2]] == [("terrain", 15360, False)]
    assert [n for s, n, _ in on_gpu if s == "terrain"] == [1024, 4096, 8192, 15360, 16384]
    assert all(physics for _, _, physics in scale.plan(default, "cpu"))
    for bad in (["--scenes", "moon"], ["--worlds", "0"], ["--worlds", "a,b"]):
        with pytest.raises(SystemExit):
            _args(bad)
    with pytest.raises(argparse.ArgumentTypeError, match="SCENE:N"):
        scale.parse_ppo_worlds("moon:5")
    assert scale.is_oom(torch.cuda.OutOfMemoryError("x"))
    assert scale.is_oom(RuntimeError("Failed to allocate 1024 bytes on device 'cuda:0'"))
    assert not scale.is_oom(RuntimeError("shape mismatch"))


@pytest.mark.slow
def test_profile_ppo_adds_a_profile_of_one_iteration(capsys):
    argv = ["--device", "cpu", "--backend", "mujoco", "--worlds", "4", "--scenes", "flat",
            "--steps", "3", "--ppo-iters", "1", "--profile-ppo", "--json"]  # fmt: skip
    assert main(["scale", *argv]) == 0
    text = capsys.readouterr().out
    assert "Profile of one PPO iteration (flat, 4 envs):" in text
    row = json.loads(text[text.index("\n{") + 1 :].splitlines()[0])
    profiled = row["ppo_profile"]
    assert profiled["steps"] == 1 and profiled["wall_ms_per_step"] > 0
    # the policy's layers, forward and backward, and Adam run in it
    names = [name for name, *_ in profiled["top"]]
    assert len(names) == 12 and {"aten::addmm", "aten::mm"} <= set(names)
