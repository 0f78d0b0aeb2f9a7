"""``python -m pgmt.bench sim`` runs and reports what it measured."""

from __future__ import annotations

import json

import pytest

from pgmt.bench.__main__ import main


def test_bench_sim_json(capsys):
    assert main(["sim", "--backend", "mujoco", "--worlds", "2", "--steps", "3", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["physics_steps_per_s"] == pytest.approx(4 * result["env_steps_per_s"])
    assert result["env_steps_per_s"] == pytest.approx(2 * 3 / result["elapsed_s"])
    assert (result["backend"], result["worlds"], result["decimation"]) == ("mujoco", 2, 4)
    for key in ("machine", "torch", "mujoco", "device"):
        assert result[key]


def test_bench_sim_table(capsys):
    assert main(["sim", "--worlds", "1", "--steps", "2", "--decimation", "2"]) == 0
    out = capsys.readouterr().out
    assert "physics_steps_per_s" in out and "env_steps_per_s" in out and "decimation" in out


def test_bench_unknown_subcommand():
    with pytest.raises(SystemExit):
        main(["nope"])
