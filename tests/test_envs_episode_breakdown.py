"""What the env logs beyond returns: what ended each episode (``episode/end/<cause>``) and
the mean value of each reward term per step (``reward/<term>``)."""

from __future__ import annotations

import math

import pytest
import torch

from pgmt.build import build_env, load_motions
from pgmt.envs.episode_stats import END_CAUSES
from pgmt.hardware import resolve_hardware, with_num_envs
from pgmt.runconfig import RunConfig

pytestmark = pytest.mark.slow
N = 16


@pytest.fixture(scope="module")
def rollout():
    """60 steps of noisy actions (most episodes fail, a few clips end), the grouped rewards
    of every step, and the stats the env reported for them."""
    cfg = with_num_envs(resolve_hardware(RunConfig(device="cpu", backend="mujoco", num_envs=N)), N)
    env = build_env(cfg, "pretrain", load_motions(cfg), 0)
    torch.manual_seed(0)
    td = env.reset()
    env.episode_stats()  # nothing before the rollout
    rewards, terminated, truncated = [], 0, 0
    for _ in range(60):
        td["action"] = 3.0 * torch.randn(N, 29)
        out, td = env.step_and_maybe_reset(td)
        rewards.append(out["next", "reward"].clone())
        terminated += int(out["next", "terminated"].sum())
        truncated += int(out["next", "truncated"].sum())
    stats = env.episode_stats()
    scales = {name: scale for name, _, scale, _, _ in env.rewards._active}
    groups = {name: env.reward_groups[g] for name, _, _, g, _ in env.rewards._active}
    names = env.reward_groups
    env.close()
    return stats, torch.cat(rewards), terminated, truncated, scales, groups, names


def test_every_finished_episode_has_an_end_and_the_failures_name_their_tests(rollout):
    stats, _, terminated, truncated, _, _, _ = rollout
    count = stats["episode/count"]
    assert count == terminated + truncated > 10
    share = {c: stats[f"episode/end/{c}"] for c in END_CAUSES}
    # tracking failures and non-finite worlds terminate, the horizon and the clip truncate
    failed = stats["episode/failure_rate"]
    assert failed == pytest.approx(terminated / count)
    assert failed + share["timeout"] + share["clip_end"] == pytest.approx(1.0)
    assert share["timeout"] == pytest.approx(stats["episode/timeout_rate"])
    tests = [share[c] for c in ("anchor_height", "anchor_ori", "ee_height")]
    # each tracking failure had at least one test holding; none holds more than all three
    assert max(tests) <= failed - share["nonfinite"] + 1e-9
    assert failed - share["nonfinite"] - 1e-9 <= sum(tests) <= 3 * failed
    assert share["clip_end"] > 0 and failed > 0.5


def test_reward_term_means_add_up_to_the_grouped_rewards(rollout):
    """Sum over a group's terms of scale x mean value = the group's mean reward per step:
    the grouped rewards come from the env's output, the term means from its statistics."""
    stats, rewards, _, _, scales, groups, names = rollout
    for g, group in enumerate(names):
        from_terms = math.fsum(
            scales[t] * stats[f"reward/{t}"] for t in scales if groups[t] == group
        )
        assert from_terms == pytest.approx(float(rewards[:, g].double().mean()), rel=1e-4)
    assert all(f"reward/{t}" in stats for t in scales)
