"""`python -m pgmt.bench scaling` on hand-made run folders."""

import json

import pytest
import yaml

from pgmt.bench.__main__ import main
from pgmt.bench.scaling import read_run, scaling_table


def _run_folder(path, world_size, num_envs, records):
    path.mkdir()
    (path / "config.yaml").write_text(yaml.safe_dump({"num_envs": num_envs}))
    (path / "seeds.json").write_text(json.dumps({"seed": 0, "world_size": world_size}))
    with open(path / "metrics.jsonl", "w") as f:
        for r in records:
            f.write(json.dumps(r) + "\n")
    return path


def _record(iteration, s_per_it, sps, mem, spread=None):
    r = {"iteration": iteration, "perf/s_per_iteration": s_per_it,
         "perf/env_steps_per_s": sps, "perf/peak_gpu_mem_gib": mem}  # fmt: skip
    if spread is not None:
        r["dist/param_spread"] = spread
    return r


@pytest.fixture
def two_runs(tmp_path):
    # two slow warm-up iterations, then three measured ones (medians 1.1 s and 110 steps/s)
    one = [_record(i, 9.0, 10.0, 0.5) for i in (1, 2)]
    one += [_record(3, 1.0, 100.0, 2.0), _record(4, 1.2, 120.0, 2.5), _record(5, 1.1, 110.0, 2.0)]
    # four GPUs; a resume repeats iteration 4: only the later record of it counts
    four = [_record(i, 9.0, 10.0, 0.5, 0.0) for i in (1, 2)]
    four += [_record(3, 1.3, 400.0, 3.0, 0.0), _record(4, 9.9, 1.0, 9.0, 0.5),
             _record(4, 1.2, 380.0, 3.5, 0.0), _record(5, 1.25, 390.0, 3.0, 0.0)]  # fmt: skip
    return (_run_folder(tmp_path / "g1", 1, 4096, one),
            _run_folder(tmp_path / "g4", 4, 4096, four))  # fmt: skip


def test_figures_are_medians_after_the_warmup_and_efficiency_is_per_gpu(two_runs):
    g1, g4 = (read_run(p, warmup=2) for p in two_runs)
    assert (g1.gpus, g1.iterations, g1.s_per_iteration, g1.env_steps_per_s) == (1, 3, 1.1, 110.0)
    assert g1.peak_gpu_mem_gib == 2.5 and g1.param_spread is None
    # the repeated iteration 4 (spread 0.5, 9 GiB) was replaced by its resumed record
    assert (g4.gpus, g4.iterations, g4.s_per_iteration, g4.env_steps_per_s) == (4, 3, 1.25, 390.0)
    assert g4.peak_gpu_mem_gib == 3.5 and g4.param_spread == 0.0
    rows = scaling_table([g4, g1]).splitlines()
    assert rows[2].split(" | ")[1:3] == ["1", "4096"]  # fewest GPUs first
    cells = rows[3].split(" | ")
    assert cells[6] == "98" and cells[7] == f"{97.5 / 110:.3f}"  # 390 / 4 per GPU, over 110
    assert cells[9].rstrip(" |") == "0"


def test_cli_prints_and_writes_the_table(two_runs, tmp_path, capsys):
    out = tmp_path / "scaling.md"
    assert main(["scaling", *map(str, two_runs), "--warmup", "2", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed == out.read_text() and printed.count("\n") == 4


def test_bad_runs_are_named(two_runs, tmp_path):
    g1, g4 = two_runs
    with pytest.raises(ValueError, match="no iterations after the first 9"):
        read_run(g1, warmup=9)
    other = _run_folder(tmp_path / "other", 2, 1024, [_record(1, 1.0, 1.0, 1.0, 0.0)])
    with pytest.raises(ValueError, match=r"different envs per GPU \[1024, 4096\]"):
        scaling_table([read_run(g1, warmup=0), read_run(other, warmup=0)])
    blind = _run_folder(tmp_path / "blind", 2, 4096, [_record(1, 1.0, 1.0, 1.0)])
    with pytest.raises(ValueError, match="2 ranks but no 'dist/param_spread'"):
        read_run(blind, warmup=0)
    with pytest.raises(FileNotFoundError, match="no config.yaml"):
        read_run(tmp_path, warmup=0)
