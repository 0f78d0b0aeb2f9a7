"""Per-group GAE against a hand-computed example and TorchRL's own GAE."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.objectives.value.functional import generalized_advantage_estimate

from pgmt.rl.gae import bootstrap_next_value, grouped_gae, normalize_and_combine


def _hand_example():
    # T = 5, G = 2; step 1 terminates, step 2 truncates (bootstraps), step 4 ends the rollout.
    reward = torch.tensor([[1.0, 0.0], [2.0, -1.0], [3.0, 0.0], [4.0, 1.0], [1.0, 0.0]])
    value = torch.tensor([[0.5, 0.0], [1.0, 0.0], [1.5, 1.0], [2.0, 0.0], [1.0, 2.0]])
    next_value = torch.tensor([[1.0, 0.0], [10.0, 7.0], [2.0, 4.0], [2.0, 2.0], [3.0, 0.0]])
    terminated = torch.tensor([[0], [1], [0], [0], [0]], dtype=torch.bool)
    truncated = torch.tensor([[0], [0], [1], [0], [0]], dtype=torch.bool)
    return reward, value, next_value, terminated, terminated | truncated


def test_grouped_gae_hand_computed():
    # gamma = lambda = 0.5 -> gamma*lambda = 0.25.
    # group 0 deltas: 1+.5*1-.5=1, 2-1=1 (terminal), 3+.5*2-1.5=2.5, 4+.5*2-2=3, 1+.5*3-1=1.5
    #   A4=1.5, A3=3+.25*1.5=3.375, A2=2.5 (done cuts), A1=1 (done cuts), A0=1+.25*1=1.25
    # group 1 deltas: 0, -1 (terminal), 0+.5*4-1=1, 1+.5*2-0=2, 0+0-2=-2
    #   A4=-2, A3=2-.5=1.5, A2=1, A1=-1, A0=-.25
    reward, value, next_value, terminated, done = _hand_example()
    n = 2  # two identical envs: rows must not mix
    args = [x.unsqueeze(0).expand(n, *x.shape) for x in (reward, value, next_value)]
    flags = [x.unsqueeze(0).expand(n, *x.shape) for x in (terminated, done)]
    adv, target = grouped_gae(*args, *flags, gamma=0.5, lmbda=0.5)
    expected = torch.tensor(
        [[1.25, -0.25], [1.0, -1.0], [2.5, 1.0], [3.375, 1.5], [1.5, -2.0]]
    ).expand(n, 5, 2)
    torch.testing.assert_close(adv, expected)
    torch.testing.assert_close(target, expected + value)


def test_grouped_gae_matches_torchrl_per_group():
    g = torch.Generator().manual_seed(3)
    n, t, groups = 3, 7, 4
    reward = torch.randn(n, t, groups, generator=g)
    value = torch.randn(n, t, groups, generator=g)
    next_value = torch.randn(n, t, groups, generator=g)
    terminated = torch.rand(n, t, 1, generator=g) < 0.2
    done = terminated | (torch.rand(n, t, 1, generator=g) < 0.2)
    adv, target = grouped_gae(reward, value, next_value, terminated, done, 0.97, 0.9)
    for k in range(groups):
        ref_adv, ref_target = generalized_advantage_estimate(
            0.97,
            0.9,
            value[..., k : k + 1],
            next_value[..., k : k + 1],
            reward[..., k : k + 1],
            done=done,
            terminated=terminated,
            time_dim=-2,
        )
        torch.testing.assert_close(adv[..., k : k + 1], ref_adv)
        torch.testing.assert_close(target[..., k : k + 1], ref_target)


def test_grouped_gae_rejects_bad_shapes():
    reward, value, next_value, terminated, done = (x.unsqueeze(0) for x in _hand_example())
    with pytest.raises(ValueError, match="terminated"):
        grouped_gae(reward, value, next_value, terminated[:, :3], done, 0.9, 0.9)
    with pytest.raises(ValueError, match="same shape"):
        grouped_gae(reward, value[..., :1], next_value, terminated, done, 0.9, 0.9)


def test_bootstrap_next_value_uses_current_value_where_next_obs_missing():
    value = torch.tensor([[[1.0, 2.0], [3.0, 4.0]]])  # [1, 2, 2]
    next_value = torch.tensor([[[5.0, 6.0], [7.0, 8.0]]])
    valid = torch.tensor([[True, False]])
    out = bootstrap_next_value(next_value, value, valid)
    torch.testing.assert_close(out, torch.tensor([[[5.0, 6.0], [3.0, 4.0]]]))


def test_normalize_and_combine_hand_computed():
    adv = torch.tensor([[1.0, 0.0], [3.0, 4.0]])  # group 0 -> [-1, 1], group 1 -> [-1, 1]
    out = normalize_and_combine(adv, torch.tensor([1.0, 0.5]), eps=0.0)
    torch.testing.assert_close(out, torch.tensor([[-1.5], [1.5]]))
    with pytest.raises(ValueError, match="weights"):
        normalize_and_combine(adv, torch.ones(3))


def _one_group_batch(n: int, t: int, extra_zero_group: bool) -> TensorDict:
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(n, t, 3, generator=g)
    next_obs = torch.randn(n, t, 3, generator=g)
    reward = torch.randn(n, t, 1, generator=g)
    if extra_zero_group:
        reward = torch.cat([reward, torch.zeros_like(reward)], -1)
    terminated = torch.rand(n, t, 1, generator=g) < 0.1
    truncated = (torch.rand(n, t, 1, generator=g) < 0.1) & ~terminated
    next_obs[truncated.squeeze(-1)] = float("nan")  # native auto-reset hides the final obs
    flags = {"terminated": terminated, "done": terminated | truncated}
    return TensorDict(
        {"obs": obs, "next": {"obs": next_obs, "reward": reward, **flags}}, batch_size=[n, t]
    )


def test_split_and_aggregate_agree_with_one_group():
    from pgmt.rl.config import PPOConfig
    from pgmt.rl.ppo import PPOUpdate
    from pgmt.rl.toy import ToyReachEnv, make_toy_actor_critic

    actor, _ = make_toy_actor_critic(ToyReachEnv(2))
    torch.manual_seed(0)
    critic = TensorDictModule(torch.nn.Linear(3, 1), in_keys=["obs"], out_keys=["state_value"])
    cfg = PPOConfig(gamma=0.9, lmbda=0.8)
    split = PPOUpdate(actor, critic, cfg, reward_groups=("a",), num_value_heads=1)
    aggregate = PPOUpdate(actor, critic, cfg, reward_groups=("a", "zero"), num_value_heads=1)
    assert split.split and not aggregate.split
    b1, b2 = _one_group_batch(4, 6, False), _one_group_batch(4, 6, True)
    split.compute_advantage(b1)
    aggregate.compute_advantage(b2)
    assert torch.isfinite(b1["advantage"]).all()
    torch.testing.assert_close(b1["advantage"], b2["advantage"])
    torch.testing.assert_close(b1["value_target"], b2["value_target"])
