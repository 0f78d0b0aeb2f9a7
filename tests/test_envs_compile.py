"""``EnvConfig.compile``: the ``torch.compile``-d step against the eager step, on the CPU.

Both envs get the same seed and actions, so they draw the same episodes and step the same
physics; only the compiled rewards, terminations and observations may differ, by float
rounding (inductor fuses and reorders float ops). Done flags must agree exactly. Covered: the
index path (the CPU default) and the sync-free path (the CUDA default, here without CUDA
graphs), in stage 1 and stage 2 (terrain, elevation map, relaxation). The compiled step
inside the env's CUDA graphs is checked by ``tests/test_envs_gpu.py``.
"""

from __future__ import annotations

import pytest
import torch
from torch._dynamo.utils import counters

from pgmt import robot, rotations
from pgmt.envs import EnvConfig, RandomizationConfig, TrackingEnv
from pgmt.envs import randomization as rnd
from pgmt.envs.config import TerminationConfig
from pgmt.envs.recovery import RecoveryPool
from pgmt.sim import default_state

N = 6
STEPS = 40


@pytest.fixture(scope="module")
def world(two_clip_world):
    return two_clip_world


def _env(world, stage: str, sync_free: bool, compile_: bool, seed: int) -> TrackingEnv:
    terrain, lib = world
    qpos, qvel = default_state(2, root_height=0.15)  # a 'fallen' recovery pool of two states
    qpos[:, 3:7] = torch.tensor([0.7071068, 0.0, -0.7071068, 0.0])
    # pushes every 2-5 steps, tight failure thresholds (terminations within the 0.3 s horizon)
    cfg = EnvConfig(
        num_envs=N, stage=stage, compile=compile_, seed=seed,
        randomization=RandomizationConfig(push_interval_s=(0.04, 0.1)),
        terminations=TerminationConfig(horizon_s=0.3, anchor_height=0.08, ee_height=0.08,
                                       recovery_grace_s=0.1),
    )  # fmt: skip
    env = TrackingEnv(cfg, lib, terrain=terrain if stage == "inject" else None,
                      recovery_pool=RecoveryPool(qpos, qvel))  # fmt: skip
    env.sync_free = sync_free
    return env


def _rollout(env: TrackingEnv, actions: torch.Tensor):
    td = env.reset()
    rollout = []
    for action in actions:
        td["action"] = action
        out, td = env.step_and_maybe_reset(td)
        rollout.append(out)
    return torch.stack(rollout)


def _assert_agree(eager, compiled) -> None:
    """Done flags equal; rewards and observations (root: each reset's first one) within 1e-5,
    the elevation map within 1e-4 (bilinear terrain heights: a stair's slope of ~4 m/m turns
    the ~2e-6 m rounding of a world xy at 20 m into ~1e-5 m)."""
    for key in ("done", "terminated", "truncated"):
        assert torch.equal(compiled["next", key], eager["next", key]), key
    torch.testing.assert_close(compiled["next", "reward"], eager["next", "reward"],
                               rtol=0, atol=1e-5)  # fmt: skip
    for root in (("obs",), ("next", "obs")):
        for name, value in eager[root].items():
            atol = 1e-4 if name == "elevation" else 1e-5
            torch.testing.assert_close(compiled[(*root, name)], value, rtol=0, atol=atol,
                                       equal_nan=True, msg=f"{root} {name}")  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize(("stage", "sync_free"), [("pretrain", False), ("inject", True)])
def test_compiled_step_matches_eager(world, stage, sync_free):
    gen = torch.Generator().manual_seed(1)
    actions = 0.6 * torch.randn(STEPS, N, robot.NUM_JOINTS, generator=gen)
    actions[3, 1, 5] = float("nan")  # the action guard, compiled into "pre" on the mask path:
    actions[4, 2] = 1e6  # a non-finite row ends its world, a huge one is clipped and counted
    torch._dynamo.reset()  # no compiled code from the other cases: the graph count below
    counters.clear()
    for cache in (rnd._INDEX_HASH, rnd._CONSTANTS, rotations._TABLES):
        cache.clear()  # as in a fresh process: compiled code must not fill them (recompiles)
    a, b = (_env(world, stage, sync_free, compile_=flag, seed=0) for flag in (False, True))
    compiled, eager = _rollout(b, actions), _rollout(a, actions)  # compiled first: cold caches
    assert b._compiled is not None and a._compiled is None
    assert not counters["graph_break"], dict(counters["graph_break"])
    # one graph per compiled part, traced once: post and observe, and on the mask path also
    # pre (delay, push draws), the record of finished episodes, the episode start and finish
    # (the index path does those eagerly)
    assert counters["stats"]["unique_graphs"] == (6 if sync_free else 2), dict(counters["stats"])
    assert eager["next", "done"].sum() >= N, "the rollout should contain resets"
    assert eager["next", "terminated"].any() and eager["next", "truncated"].any()
    _assert_agree(eager, compiled)
    for name in ("clip_id", "start_frame", "episode_seed", "step_count", "fail_count"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    torch.testing.assert_close(a.history.buf, b.history.buf, rtol=0, atol=1e-5)
    stats_a, stats_b = a.episode_stats(), b.episode_stats()
    assert stats_a == pytest.approx(stats_b, rel=1e-5, nan_ok=True)
    assert stats_b["env/nonfinite_worlds"] == 1.0 and stats_b["env/clipped_action_fraction"] > 0
    # a second compiled env, on the other step path, reuses the compiled code (no guard is on
    # the env object): it must compute with its own tensors, not the first env's
    c, d = (_env(world, stage, not sync_free, compile_=flag, seed=7) for flag in (False, True))
    eager2, compiled2 = _rollout(c, actions), _rollout(d, actions)
    assert not torch.equal(eager2["next", "reward"], eager["next", "reward"])
    _assert_agree(eager2, compiled2)
