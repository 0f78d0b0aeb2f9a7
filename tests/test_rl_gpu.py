"""The training loop on CUDA (skipped without a GPU)."""

import pytest
import torch

from pgmt.rl.config import PPOConfig, TrainerConfig
from pgmt.rl.toy import ToyReachEnv, make_toy_actor_critic
from pgmt.rl.trainer import Trainer


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize("graph_policy", [False, True])
def test_trainer_runs_on_cuda_and_acts_with_the_updated_weights(tmp_path, graph_policy):
    torch.manual_seed(0)
    env = ToyReachEnv(512, device="cuda")
    actor, critic = make_toy_actor_critic(env)
    actor.to("cuda")
    critic.to("cuda")
    cfg = TrainerConfig(wandb=False, progress_bar=False, max_iterations=6, save_every=3,
                        cuda_graph_policy=graph_policy)  # fmt: skip
    trainer = Trainer(env, actor, critic, PPOConfig(), cfg, tmp_path)
    records = [trainer.iterate() for _ in range(6)]
    # the collector acted with the weights being trained: the ratio starts at 1 every iteration
    assert all(r["ppo/initial_ratio_error"] < 1e-4 for r in records)
    assert records[-1]["perf/peak_gpu_mem_gib"] > 0
    assert trainer.save().is_file()
