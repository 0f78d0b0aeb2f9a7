"""A tiny batched reaching task with grouped rewards, for PPO tests and smoke runs.

A point in the plane moves by ``0.1 * clip(action, -1, 1)`` per step towards a random target.
Reward groups: ``track`` = 1 - |target - p| (m), ``effort`` = -0.05 |a|^2. Leaving the 1.5 m
box terminates (``terminated``); 32 steps truncate. The env follows the pgmt env contract:
batch ``[N]``, ``("next", "reward") [N, G]``, done flags ``[N, 1]``, native auto-reset,
``reward_groups``, ``episode_stats()``, ``state_dict()/load_state_dict()``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase
from torchrl.modules import IndependentNormal, ProbabilisticActor


class ToyReachEnv(EnvBase):
    """Batched 2-D reaching with reward groups ``("track", "effort")``.

    Observations: ``("obs", "proprio") [N, 4]`` = (target - p, p) and
    ``("obs", "privileged") [N, 1]`` = normalised time in episode. Action ``[N, 2]``.
    """

    reward_groups = ("track", "effort")
    horizon = 32

    def __init__(self, num_envs: int, device: str | torch.device = "cpu", seed: int = 0):
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        # TorchRL reads this flag from the instance __dict__ (a class attribute is ignored)
        self._torchrl_native_autoreset = True
        n = num_envs
        self.observation_spec = Composite(
            obs=Composite(
                proprio=Unbounded((n, 4), device=self.device),
                privileged=Unbounded((n, 1), device=self.device),
                shape=(n,),
                device=self.device,
            ),
            shape=(n,),
            device=self.device,
        )
        self.action_spec = Bounded(-1.0, 1.0, (n, 2), device=self.device)
        self.reward_spec = Unbounded((n, len(self.reward_groups)), device=self.device)
        self.done_spec = Composite(
            done=Categorical(2, (n, 1), dtype=torch.bool, device=self.device),
            terminated=Categorical(2, (n, 1), dtype=torch.bool, device=self.device),
            truncated=Categorical(2, (n, 1), dtype=torch.bool, device=self.device),
            shape=(n,),
            device=self.device,
        )
        self.rng = torch.Generator(device=self.device)
        self.rng.manual_seed(seed)
        self.pos = torch.zeros(n, 2, device=self.device)  # [N, 2] m
        self.target = torch.zeros(n, 2, device=self.device)  # [N, 2] m
        self.step_count = torch.zeros(n, dtype=torch.long, device=self.device)  # [N]
        self._resume_pending = False
        self._finished = {"count": 0.0, "reached": 0.0}
        self._respawn(torch.ones(n, dtype=torch.bool, device=self.device))

    def _respawn(self, mask: torch.Tensor) -> None:
        n = int(mask.shape[0])
        pos = (torch.rand(n, 2, generator=self.rng, device=self.device) * 2 - 1) * 0.5
        target = (torch.rand(n, 2, generator=self.rng, device=self.device) * 2 - 1) * 0.8
        m = mask.unsqueeze(-1)
        self.pos = torch.where(m, pos, self.pos)
        self.target = torch.where(m, target, self.target)
        self.step_count = torch.where(mask, torch.zeros_like(self.step_count), self.step_count)

    def _obs(self) -> TensorDict:
        proprio = torch.cat([self.target - self.pos, self.pos], -1)  # [N, 4]
        privileged = (self.step_count.float() / self.horizon).unsqueeze(-1)  # [N, 1]
        return TensorDict(
            {"obs": {"proprio": proprio, "privileged": privileged}},
            batch_size=self.batch_size,
            device=self.device,
        )

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        if self._resume_pending:
            self._resume_pending = False  # continue the episodes restored by load_state_dict
        else:
            mask = None if tensordict is None else tensordict.get("_reset", None)
            mask = torch.ones_like(self.step_count, dtype=torch.bool) if mask is None else mask
            self._respawn(mask.reshape(-1))
        out = self._obs()
        zeros = torch.zeros(*self.batch_size, 1, dtype=torch.bool, device=self.device)
        out.update({"done": zeros, "terminated": zeros.clone(), "truncated": zeros.clone()})
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").clamp(-1.0, 1.0)  # [N, 2]
        self.pos = self.pos + 0.1 * action
        self.step_count = self.step_count + 1
        dist = (self.target - self.pos).norm(dim=-1)  # [N] m
        reward = torch.stack([1.0 - dist, -0.05 * action.pow(2).sum(-1)], -1)  # [N, G]
        terminated = (self.pos.abs() > 1.5).any(-1)  # [N]
        truncated = (self.step_count >= self.horizon) & ~terminated
        done = terminated | truncated
        self._finished["count"] += done.sum().item()
        self._finished["reached"] += (done & (dist < 0.1)).sum().item()
        self._respawn(done)  # native auto-reset: the returned observation is the new episode's
        out = self._obs()
        out.update(
            {
                "reward": reward,
                "done": done.unsqueeze(-1),
                "terminated": terminated.unsqueeze(-1),
                "truncated": truncated.unsqueeze(-1),
            }
        )
        return out

    def _set_seed(self, seed: int | None) -> None:
        self.rng.manual_seed(0 if seed is None else seed)

    def episode_stats(self) -> dict[str, float]:
        """Fraction of episodes finished within 0.1 m of the target since the last call."""
        count = self._finished["count"]
        stats = {"episode/reach_rate": self._finished["reached"] / count if count else 0.0}
        self._finished = {"count": 0.0, "reached": 0.0}
        return stats

    def state_dict(self) -> dict:
        """Episode state and generator; the next ``reset()`` continues these episodes."""
        return {
            "pos": self.pos.clone(),
            "target": self.target.clone(),
            "step_count": self.step_count.clone(),
            "rng": self.rng.get_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.pos = state["pos"].to(self.device)
        self.target = state["target"].to(self.device)
        self.step_count = state["step_count"].to(self.device)
        self.rng.set_state(state["rng"].cpu())
        self._resume_pending = True


class _GaussianHead(nn.Module):
    """hidden -> (loc, scale) with a state-independent log-std."""

    def __init__(self, hidden: int, action_dim: int, init_std: float = 1.0):
        super().__init__()
        self.loc = nn.Linear(hidden, action_dim)
        self.log_std = nn.Parameter(torch.full((action_dim,), float(init_std)).log())

    def forward(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc = self.loc(h)
        return loc, self.log_std.exp().expand_as(loc)


class _ValueHead(nn.Module):
    """(hidden, privileged) -> [.., V] values."""

    def __init__(self, hidden: int, privileged_dim: int, num_values: int):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(hidden + privileged_dim, hidden), nn.Tanh(), nn.Linear(hidden, num_values)
        )

    def forward(self, h: torch.Tensor, privileged: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([h, privileged], -1))


def make_toy_actor_critic(
    env: ToyReachEnv, num_values: int | None = None, hidden: int = 64
) -> tuple[ProbabilisticActor, TensorDictSequential]:
    """Actor and critic sharing one trunk over ``("obs", "proprio")``.

    ``num_values`` = G (split critic, default) or 1 (aggregate). The actor samples
    ``"action"`` from an independent normal and writes ``"action_log_prob"``.
    """
    num_values = len(env.reward_groups) if num_values is None else num_values
    trunk = TensorDictModule(
        nn.Sequential(nn.Linear(4, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh()),
        in_keys=[("obs", "proprio")],
        out_keys=["hidden"],
    )
    actor = ProbabilisticActor(
        TensorDictSequential(
            trunk, TensorDictModule(_GaussianHead(hidden, 2), ["hidden"], ["loc", "scale"])
        ),
        in_keys=["loc", "scale"],
        distribution_class=IndependentNormal,
        return_log_prob=True,
    )
    critic = TensorDictSequential(
        trunk,
        TensorDictModule(
            _ValueHead(hidden, 1, num_values),
            in_keys=["hidden", ("obs", "privileged")],
            out_keys=["state_value"],
        ),
    )
    return actor, critic


def main(argv: list[str] | None = None) -> None:
    """Smoke/benchmark command: PPO on the toy task, prints s/iteration and the final return.

    ``python -m pgmt.rl.toy --num-envs 4096 --iterations 20 --device cuda --run-dir runs/toy``
    """
    import argparse

    from pgmt.rl.config import PPOConfig, TrainerConfig
    from pgmt.rl.logger import read_metrics
    from pgmt.rl.trainer import Trainer

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--run-dir", default="runs/toy")
    parser.add_argument("--hidden", type=int, default=64)
    args = parser.parse_args(argv)
    torch.manual_seed(0)
    env = ToyReachEnv(args.num_envs, device=args.device)
    actor, critic = make_toy_actor_critic(env, hidden=args.hidden)
    actor.to(env.device)
    critic.to(env.device)
    cfg = TrainerConfig(max_iterations=args.iterations, loggers=["jsonl"], save_every=args.iterations)
    trainer = Trainer(env, actor, critic, PPOConfig(), cfg, args.run_dir)
    trainer.train()
    records = read_metrics(f"{args.run_dir}/metrics.jsonl")
    steady = records[len(records) // 2 :]
    s_per_it = sum(r["perf/s_per_iteration"] for r in steady) / len(steady)
    print(
        f"device={env.device} N={args.num_envs} T={cfg.steps_per_env}: "
        f"{s_per_it:.4f} s/iteration, {args.num_envs * cfg.steps_per_env / s_per_it:.0f} "
        f"env-steps/s (second half), peak GPU {records[-1]['perf/peak_gpu_mem_gib']:.3f} GiB, "
        f"return/track {records[-1]['episode/return/track']}"
    )


if __name__ == "__main__":
    main()
