"""The training loop on CUDA (skipped without a GPU)."""

import pytest
import torch

from pgmt.rl.config import PPOConfig, TrainerConfig
from pgmt.rl.toy import ToyReachEnv, make_toy_actor_critic
from pgmt.rl.trainer import Trainer


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_trainer_runs_on_cuda_and_acts_with_the_updated_weights(tmp_path):
    torch.manual_seed(0)
    env = ToyReachEnv(512, device="cuda")
    actor, critic = make_toy_actor_critic(env)
    actor.to("cuda")
    critic.to("cuda")
    cfg = TrainerConfig(wandb=False, progress_bar=False, max_iterations=6, save_every=3)
    trainer = Trainer(env, actor, critic, PPOConfig(), cfg, tmp_path)
    records = [trainer.iterate() for _ in range(6)]
    # the collector acted with the weights being trained: the ratio starts at 1 every iteration
    assert all(r["ppo/initial_ratio_error"] < 1e-4 for r in records)
    assert records[-1]["perf/peak_gpu_mem_gib"] > 0
    assert trainer.save().is_file()


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_trainer_resumes_on_cuda(tmp_path):
    """A checkpoint loads back onto the GPU (generator states must stay CPU byte tensors) and
    training goes on from its iteration."""
    torch.manual_seed(0)
    cfg = TrainerConfig(wandb=False, progress_bar=False, max_iterations=4, save_every=2)

    def make() -> Trainer:
        env = ToyReachEnv(256, device="cuda")
        actor, critic = make_toy_actor_critic(env)
        return Trainer(env, actor.to("cuda"), critic.to("cuda"), PPOConfig(), cfg, tmp_path)

    first = make()
    for _ in range(2):
        first.iterate()
    path = first.save()
    second = make()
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
def test_trainer_phases_fit_inside_the_iteration_on_cuda(tmp_path):
    torch.manual_seed(0)
    env = ToyReachEnv(512, device="cuda")
    actor, critic = make_toy_actor_critic(env)
    cfg = TrainerConfig(wandb=False, progress_bar=False, max_iterations=3)
    trainer = Trainer(env, actor.to("cuda"), critic.to("cuda"), PPOConfig(), cfg, tmp_path)
    for record in [trainer.iterate() for _ in range(3)]:
        phases = [record[f"perf/{p}_s"] for p in ("collect", "advantage", "update")]
        assert min(phases) > 0 and sum(phases) <= record["perf/s_per_iteration"]
