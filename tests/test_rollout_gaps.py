"""The rollout comparison behind the GPU graph-step test, on synthetic rollouts: physics-like
drift (growing within an episode, gone after a reset) passes; each kind of capture bug fails."""

from __future__ import annotations

import pytest
import torch

from rollout_gaps import rollout_disagreements, rollout_summary

T, N = 40, 16
FIELDS = ("reward", "proprio", "privileged", "reference")
RESET_STEPS = (14, 29)  # every env restarts after 15 steps (a 0.3-s horizon at 50 Hz)


def _eager() -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    done = torch.zeros(T, N, dtype=torch.bool)
    done[list(RESET_STEPS)] = True
    dims = {"state": 71, "reward": 3, "proprio": 96, "privileged": 20, "reference": 50}
    out = {k: torch.randn(T, N, d, generator=g) for k, d in dims.items()}
    out["reward"] = out["reward"].sigmoid()
    return {"done": done, **out}


def _drifted(run: dict[str, torch.Tensor], scale: float, cap: float) -> dict[str, torch.Tensor]:
    """``run`` plus chaos-like drift in envs 0-3: from ``scale`` growing 3x a step since the
    last reset, at most ``cap``; a restart state (and its reset-free observations) has none."""
    since = torch.zeros(T, dtype=torch.long)
    for t in range(1, T):
        since[t] = 0 if t - 1 in RESET_STEPS else since[t - 1] + 1
    size = (scale * 3.0 ** since.double()).clamp_max(cap).float()  # [T]
    out = dict(run)
    for k in ("state", *FIELDS):
        d = torch.zeros_like(run[k])
        d[:, :4] = size.view(T, 1, 1)
        if k in ("state", "proprio", "reference"):
            d[list(RESET_STEPS)] = 0.0
        out[k] = run[k] + d
    return out


def _runs():
    eager = _eager()
    # as on the cards: two eager runs stay within 1e-6, the other run drifts 5e-3 (1e-3 of range)
    return eager, _drifted(eager, 1e-8, 1e-6), _drifted(eager, 1e-7, 5e-3)


def test_physics_like_drift_agrees():
    eager, eager2, other = _runs()
    assert rollout_disagreements(eager, eager2, other, FIELDS) == []
    assert rollout_disagreements(eager, eager2, eager, FIELDS) == []
    summary = rollout_summary(eager, eager2, other, FIELDS).splitlines()
    assert [line.split(":")[0] for line in summary] == ["state", *FIELDS]
    # the first steps each drift reaches its cap: 1e-7 x 3^10 > 5e-3, 1e-8 x 3^5 > 1e-6
    assert summary[1] == "reward: other-eager 5.0e-03 at step 10, eager-eager 1.0e-06 at step 5"


def test_one_env_far_off_late_in_an_episode_is_chaos():
    """One env 2% of the range away late in an episode, far beyond the eager pair's worst gap,
    while the other envs agree: chaos (an H200's worst env did that in session 11)."""
    eager, eager2, other = _runs()
    other = dict(other)
    other["proprio"] = other["proprio"].clone()
    other["proprio"][26, 9] += 0.02 * other["proprio"].abs().max()
    assert rollout_disagreements(eager, eager2, other, FIELDS) == []


def _stale_reward(other):  # the reward of the step before (a stale input from the first replay)
    other["reward"] = torch.cat((other["reward"][:1], other["reward"][:-1]))


def _slightly_off_reward(other):  # every env 1e-3 off from the first replay (within the drift)
    other["reward"] = other["reward"] + 1e-3 * (torch.arange(T) >= 1).view(T, 1, 1)


def _baked_proprio(other):  # a value baked in at capture: step 1's proprio ever after
    other["proprio"] = other["proprio"][1:2].expand(T, -1, -1).clone()


def _wrong_reset_row(other):  # env 5's restart state is another env's
    other["state"] = other["state"].clone()
    other["state"][29, 5] = other["state"][29, 6]


def _late_drift(other):  # privileged off by 5% of its range late in the rollout, in every env
    other["privileged"] = other["privileged"].clone()
    other["privileged"][35:] += 0.05 * other["privileged"].abs().max()


def _done_flip(other):
    other["done"] = other["done"].clone()
    other["done"][20, 3] = True


def _nan(other):
    other["reference"] = other["reference"].clone()
    other["reference"][10, 2, 0] = float("nan")


@pytest.mark.parametrize(
    "bug, rule",
    [(_stale_reward, "reward, steps < 2"), (_slightly_off_reward, "reward, steps < 2"),
     (_baked_proprio, "proprio, after a reset"),
     (_wrong_reset_row, "state after a reset"), (_late_drift, "privileged, median env"),
     (_done_flip, "done differs"), (_nan, "reference: finite entries differ")],
)  # fmt: skip
def test_capture_bugs_disagree(bug, rule):
    eager, eager2, other = _runs()
    other = dict(other)
    bug(other)
    found = rollout_disagreements(eager, eager2, other, FIELDS)
    assert any(f.startswith(rule) for f in found), found
    assert found[-1].startswith("state other-eager: ")  # the diagnostic profile closes the list
    assert len(found[-1].split("\n")[0].split()) == 2 + T  # one figure per step
