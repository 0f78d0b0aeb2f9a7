"""Data-parallel PPO on two CPU processes (gloo, launched like torchrun)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from pgmt.rl.checkpoint import load_checkpoint
from pgmt.rl.trainer import checkpoint_path

WORKER = Path(__file__).with_name("rl_ddp_worker.py")


@pytest.mark.slow
def test_two_ranks_stay_identical_after_updates(tmp_path):
    env = dict(os.environ, OMP_NUM_THREADS="1", WANDB_MODE="disabled")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2"]
    result = subprocess.run(
        [*cmd, str(WORKER), str(tmp_path)], env=env, capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    r0 = torch.load(tmp_path / "rank0.pt", weights_only=False)
    r1 = torch.load(tmp_path / "rank1.pt", weights_only=False)
    assert r0["world_size"] == 2
    # each rank collected its own data (seed + rank) ...
    assert not torch.allclose(r0["env_pos"], r1["env_pos"])
    # ... yet parameters, normaliser statistics and learning rate agree exactly
    for key, value in r0["params"].items():
        torch.testing.assert_close(r1["params"][key], value, rtol=0, atol=0)
    for key, value in r0["normalizer"].items():
        torch.testing.assert_close(r1["normalizer"][key], value, rtol=0, atol=0)
    assert r0["lr"] == r1["lr"]
    # normaliser counts samples of both ranks: 2 iterations x 2 ranks x 16 envs x 8 steps
    assert r0["normalizer"]["obs__proprio__count"].item() == 2 * 2 * 16 * 8
    # only rank 0 writes; its checkpoint holds both ranks' env and RNG states
    state = load_checkpoint(checkpoint_path(tmp_path / "run", 2))
    assert state["world_size"] == 2 and len(state["ranks"]) == 2
    assert not torch.equal(state["ranks"][0]["env"]["pos"], state["ranks"][1]["env"]["pos"])
    records = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").open()]
    assert len(records) == 2
    # every iteration logs the ranks' largest parameter difference: none
    assert [r["dist/param_spread"] for r in records] == [0.0, 0.0]
    assert r0["spread_equal"] == r1["spread_equal"] == 0.0
    first = next(iter(r0["params"].values())).view(-1)[0]
    expected = float((first + 0.25) - first)  # 0.25 up to float32 rounding
    assert r0["spread_perturbed"] == r1["spread_perturbed"] == pytest.approx(expected, abs=1e-12)
