"""The training loop on CUDA (skipped without a GPU)."""

import pytest
import torch

from pgmt.rl.config import PPOConfig, TrainerConfig
from pgmt.rl.toy import ToyReachEnv, make_toy_actor_critic
from pgmt.rl.trainer import Trainer


def _cuda_trainer(run_dir, num_envs: int, **options) -> Trainer:
    """The toy task's trainer with env, actor and critic on the GPU."""
    env = ToyReachEnv(num_envs, device="cuda")
    actor, critic = make_toy_actor_critic(env)
    cfg = TrainerConfig(loggers=["jsonl"], progress_bar=False, **options)
    return Trainer(env, actor.to("cuda"), critic.to("cuda"), PPOConfig(), cfg, run_dir)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_trainer_runs_on_cuda_and_acts_with_the_updated_weights(tmp_path):
    torch.manual_seed(0)
    trainer = _cuda_trainer(tmp_path, 512, max_iterations=6, save_every=3)
    records = [trainer.iterate() for _ in range(6)]
    # the collector acted with the weights being trained: the ratio starts at 1 every iteration
    assert all(r["ppo/initial_ratio_error"] < 1e-4 for r in records)
    assert records[-1]["perf/peak_gpu_mem_gib"] > 0
    # torch's cache keeps what its peak reserved, so the card holds at least that peak
    assert records[-1]["perf/card_mem_gib"] >= records[-1]["perf/peak_gpu_mem_gib"]
    # the phases, on the device's clock, fit inside the iteration's wall time
    for record in records:
        phases = [record[f"perf/{p}_s"] for p in ("collect", "advantage", "update")]
        assert min(phases) > 0 and sum(phases) <= record["perf/s_per_iteration"]
    assert trainer.save().is_file()


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_trainer_resumes_on_cuda(tmp_path):
    """A checkpoint loads back onto the GPU (generator states must stay CPU byte tensors) and
    training goes on from its iteration."""
    torch.manual_seed(0)
    first = _cuda_trainer(tmp_path, 256, max_iterations=4, save_every=2)
    for _ in range(2):
        first.iterate()
    path = first.save()
    second = _cuda_trainer(tmp_path, 256, max_iterations=4, save_every=2)
    second.resume(path)
    assert second.iteration == 2
    assert second.iterate()["ppo/initial_ratio_error"] < 1e-4


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_phase_clock_charges_queued_kernels_to_the_phase_that_queued_them():
    from pgmt.rl.phases import PhaseClock

    a = torch.randn(4096, 4096, device="cuda")
    torch.cuda.synchronize()
    clock = PhaseClock(torch.device("cuda"))
    for _ in range(20):  # tens of ms of device work, queued in microseconds of host time
        a = (a @ a).tanh_()
    clock.mark("queue")
    clock.mark("nothing")  # the host is here long before the device is
    seconds = clock.seconds()
    assert seconds["queue"] > 100 * seconds["nothing"] and seconds["queue"] > 1e-3


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_release_cache_empties_torchs_cache_once_an_iteration(tmp_path, monkeypatch):
    calls = []
    real = torch.cuda.empty_cache

    def counted():
        calls.append(1)
        real()

    monkeypatch.setattr(torch.cuda, "empty_cache", counted)
    for release, expected in ((False, 0), (True, 3)):
        calls.clear()
        trainer = _cuda_trainer(tmp_path / str(release), 256, max_iterations=3,
                                release_cache=release)  # fmt: skip
        for _ in range(3):
            trainer.iterate()
        assert len(calls) == expected, (release, calls)
