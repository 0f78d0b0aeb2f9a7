"""Data-parallel PPO on two CPU processes (gloo, launched like torchrun); the process-group
session of the entry point."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import torch.distributed as dist

from pgmt.rl.checkpoint import load_checkpoint
from pgmt.rl.distributed import distributed_session
from pgmt.rl.trainer import checkpoint_path

WORKER = Path(__file__).with_name("rl_ddp_worker.py")


TWO_GPUS = pytest.mark.skipif(torch.cuda.device_count() < 2, reason="needs 2 CUDA devices")
BACKENDS = [
    pytest.param("gloo", marks=pytest.mark.slow),
    pytest.param("nccl", marks=[pytest.mark.gpu, TWO_GPUS]),
]


def _run_worker(tmp_path, mode: str, backend: str, timeout_s: float) -> None:
    """Two ranks of ``rl_ddp_worker.py`` in ``mode`` on ``backend``, launched like torchrun."""
    env = dict(os.environ, OMP_NUM_THREADS="1", WANDB_MODE="disabled")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2"]
    result = subprocess.run([*cmd, str(WORKER), str(tmp_path), mode, backend], env=env,
                            capture_output=True, text=True, timeout=timeout_s)  # fmt: skip
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]


@pytest.mark.parametrize("backend", BACKENDS)
def test_two_ranks_stay_identical_after_updates(tmp_path, backend):
    _run_worker(tmp_path, "main", backend, timeout_s=300)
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
    # the env statistics of both ranks as one: rank 0 had no episode, rank 1 three of 12 steps each
    for r in records:
        assert (r["episode/count"], r["episode/length_mean"], r["curriculum/x"]) == (3, 12, 2)
    assert r0["spread_equal"] == r1["spread_equal"] == 0.0
    first = next(iter(r0["params"].values())).view(-1)[0]
    expected = float((first + 0.25) - first)  # 0.25 up to float32 rounding
    assert r0["spread_perturbed"] == r1["spread_perturbed"] == pytest.approx(expected, abs=1e-12)
    # the session destroyed its group on both ranks (a gloo group left to exit can abort)
    assert r0["group_destroyed"] and r1["group_destroyed"]


@pytest.mark.parametrize("backend", BACKENDS)
def test_one_ranks_spent_budget_stops_every_rank(tmp_path, backend):
    """Rank 0's budget runs out after its first iteration, rank 1's never: both stop there
    (rank 1 going on alone would hang in the next collective), and both find the checkpoint
    that rank 0 writes late once `train` returns."""
    _run_worker(tmp_path, "budget", backend, timeout_s=120)
    for rank in (0, 1):
        out = torch.load(tmp_path / f"rank{rank}.pt", weights_only=False)
        assert out == {"reason": "budget", "iteration": 1, "latest": "iter_0000001.pt"}, rank
    assert checkpoint_path(tmp_path / "run", 1).is_file()


class _FakeGroup:
    """Stands in for torch.distributed's process-group state (two ranks, this one rank 0)."""

    def __init__(self, initialized: bool = False):
        self.initialized, self.created, self.destroyed = initialized, 0, 0

    def install(self, monkeypatch, world_size: int = 2):
        monkeypatch.setenv("WORLD_SIZE", str(world_size))
        monkeypatch.setenv("LOCAL_RANK", "0")
        monkeypatch.setattr(dist, "is_initialized", lambda: self.initialized)
        monkeypatch.setattr(dist, "init_process_group", self._init)
        monkeypatch.setattr(dist, "destroy_process_group", self._destroy)
        monkeypatch.setattr(dist, "get_rank", lambda: 0)
        monkeypatch.setattr(dist, "get_world_size", lambda: world_size)
        return self

    def _init(self, backend):
        self.initialized, self.created = True, self.created + 1

    def _destroy(self):
        self.initialized, self.destroyed = False, self.destroyed + 1


def test_session_destroys_the_group_it_created_when_the_block_ends(monkeypatch):
    group = _FakeGroup().install(monkeypatch)
    with distributed_session("gloo") as info:
        assert group.initialized and info.world_size == 2
    assert (group.created, group.destroyed, group.initialized) == (1, 1, False)


def test_session_destroys_its_group_when_the_block_raises(monkeypatch):
    group = _FakeGroup().install(monkeypatch)
    with pytest.raises(RuntimeError, match="boom"), distributed_session("gloo"):
        raise RuntimeError("boom")
    assert (group.created, group.destroyed) == (1, 1)


def test_session_leaves_a_group_it_did_not_create(monkeypatch):
    group = _FakeGroup(initialized=True).install(monkeypatch)
    with distributed_session("gloo"):
        pass
    assert (group.created, group.destroyed, group.initialized) == (0, 0, True)
    single = _FakeGroup().install(monkeypatch, world_size=1)  # a plain python launch
    with distributed_session("gloo") as info:
        assert info.world_size == 1 and single.created == 0
        single._init("gloo")  # a group made inside the block is not the session's
    assert (single.destroyed, single.initialized) == (0, True)
