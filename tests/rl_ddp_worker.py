"""Worker for test_rl_distributed: ``torchrun --nproc_per_node=2 rl_ddp_worker.py OUT_DIR
[main|budget] [gloo|nccl]`` (default ``main gloo``; nccl: each rank on its own GPU).

Each rank trains the toy task with its own env and seed on gloo, then writes its parameters,
normaliser, learning rate, env state, `rank_spread` readings and whether `distributed_session`
destroyed its process group to ``OUT_DIR/rank<r>.pt``; its env reports rank-dependent episode
statistics, which the trainer combines.

``budget``: only rank 0's time budget runs out (as when the ranks'
clocks started apart), and rank 0 writes its checkpoint late; each rank writes why it stopped,
at which iteration, and the latest checkpoint it found when `Trainer.train` returned.
"""

import sys
import time
from pathlib import Path

import torch
import torch.distributed as dist

from pgmt.rl import trainer as trainer_module
from pgmt.rl.config import PPOConfig, TrainerConfig
from pgmt.rl.distributed import distributed_session, rank_spread
from pgmt.rl.toy import ToyReachEnv, make_toy_actor_critic
from pgmt.rl.trainer import Trainer, latest_checkpoint


def _device(backend: str, local_rank: int) -> str:
    return f"cuda:{local_rank}" if backend == "nccl" else "cpu"


def budget_stop(out_dir: Path, backend: str) -> None:
    torch.set_num_threads(1)
    with distributed_session(backend) as info:
        env = ToyReachEnv(16, device=_device(backend, info.local_rank))
        actor, critic = make_toy_actor_critic(env, hidden=16)
        actor.to(env.device), critic.to(env.device)
        budget_s = 1e-6 if info.rank == 0 else 1e9
        cfg = TrainerConfig(seed=3, steps_per_env=8, save_every=100, loggers=["jsonl"],
                            progress_bar=False, time_budget_s=budget_s)  # fmt: skip
        trainer = Trainer(env, actor, critic, PPOConfig(), cfg, out_dir / "run")
        if info.rank == 0:  # a slow disk: rank 0 writes the checkpoint late
            real_save = trainer_module.save_checkpoint

            def late_save(*args, **kwargs):
                time.sleep(2.0)
                return real_save(*args, **kwargs)

            trainer_module.save_checkpoint = late_save
        reason = trainer.train(5)
        latest = latest_checkpoint(out_dir / "run")  # read at once, as pgmt.run does
        result = {"reason": reason, "iteration": trainer.iteration,
                  "latest": None if latest is None else latest.name}  # fmt: skip
    torch.save(result, out_dir / f"rank{info.rank}.pt")


def main(out_dir: Path, backend: str) -> None:
    torch.set_num_threads(1)
    with distributed_session(backend) as info:
        torch.manual_seed(1000 + info.rank)  # different weights: the trainer broadcasts rank 0's
        env = ToyReachEnv(16, device=_device(backend, info.local_rank))
        actor, critic = make_toy_actor_critic(env, hidden=16)
        actor.to(env.device), critic.to(env.device)
        # env statistics of this rank: rank 0 finished no episode, rank 1 three of 12 steps each
        env.episode_stats = lambda: (
            {"episode/count": 0.0, "episode/length_mean": float("nan"), "curriculum/x": 1.0}
            if info.rank == 0
            else {"episode/count": 3.0, "episode/length_mean": 12.0, "curriculum/x": 3.0}
        )
        cfg = TrainerConfig(seed=3, steps_per_env=8, save_every=2, loggers=["jsonl"], progress_bar=False)
        trainer = Trainer(env, actor, critic, PPOConfig(), cfg, out_dir / "run")
        trainer.train(2)
        result = {
            "params": {k: v.cpu().clone() for k, v in trainer.model.state_dict().items()},
            "normalizer": {k: v.cpu().clone() for k, v in trainer.normalizer.state_dict().items()},
            "lr": trainer.ppo.lr,
            "env_pos": env.pos.cpu().clone(),
            "world_size": info.world_size,
        }
        # the spread check itself: zero now, and it sees a difference put on one rank
        result["spread_equal"] = rank_spread(trainer.model.parameters())
        with torch.no_grad():
            next(trainer.model.parameters()).view(-1)[0] += 0.25 * info.rank
        result["spread_perturbed"] = rank_spread(trainer.model.parameters())
    result["group_destroyed"] = not dist.is_initialized()
    torch.save(result, out_dir / f"rank{info.rank}.pt")


if __name__ == "__main__":
    out, mode, backend = (sys.argv[1:] + ["main", "gloo"])[:3]
    {"main": main, "budget": budget_stop}[mode](Path(out), backend)
