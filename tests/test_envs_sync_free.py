"""The sync-free step (masks over all envs, the CUDA default) against the index path.

Both paths run the same per-episode arithmetic; with every episode fixed by a spec they must
give the same rollout. On the mjwarp backend the sync-free step must not read a single tensor
value on the host (`pgmt.hostsync.HostReads`: what would synchronise on a GPU).
"""

from __future__ import annotations

import pytest
import torch

from pgmt import robot
from pgmt.envs import EnvConfig, RandomizationConfig, TrackingEnv
from pgmt.envs.config import TerminationConfig
from pgmt.envs.recovery import RecoveryPool
from pgmt.hostsync import HostReads
from pgmt.sim import default_state

N = 6


@pytest.fixture(scope="module")
def world(two_clip_world):
    return two_clip_world


def _pool() -> RecoveryPool:
    """Two hand-made 'fallen' states: the default pose lying on its back at two heights."""
    qpos, qvel = default_state(2, root_height=0.15)
    qpos[:, 3:7] = torch.tensor([0.7071068, 0.0, -0.7071068, 0.0])  # pitched onto its back
    qpos[1, 2] = 0.2
    return RecoveryPool(qpos, qvel)


def _env(world, stage: str, backend: str = "mujoco", sync_free: bool = False) -> TrackingEnv:
    terrain, lib = world
    # pushes every 2-5 steps, tight failure thresholds (terminations within the 0.3 s horizon)
    cfg = EnvConfig(
        num_envs=N, stage=stage, backend=backend,
        randomization=RandomizationConfig(push_interval_s=(0.04, 0.1)),
        terminations=TerminationConfig(horizon_s=0.3, anchor_height=0.08, ee_height=0.08,
                                       recovery_grace_s=0.1),
    )  # fmt: skip
    env = TrackingEnv(cfg, lib, terrain=terrain if stage == "inject" else None,
                      recovery_pool=_pool())  # fmt: skip
    env.sync_free = sync_free
    return env


def _specs(env: TrackingEnv, round_: int) -> None:
    """A spec for every env's next episode (clip, frame, seed, tile all fixed by ``round_``)."""
    ids = torch.arange(N)
    kw = {}
    if env.inject:
        kw = dict(terrain_levels=(ids + round_) % 3, terrain_cols=(2 * ids + round_) % 5)
    env.set_episode_specs(ids, (ids + round_) % 2, (7 * ids + 3 * round_) % 60,
                          100 * round_ + ids, **kw)  # fmt: skip


@pytest.mark.parametrize("stage", ["pretrain", "inject"])
def test_sync_free_rollout_equals_index_path(world, stage):
    envs = [_env(world, stage, sync_free=flag) for flag in (False, True)]
    gen = torch.Generator().manual_seed(1)
    actions = 0.6 * torch.randn(40, N, robot.NUM_JOINTS, generator=gen)
    tds, outs = [], []
    for env in envs:
        _specs(env, 0)
        td = env.reset()
        rollout = []
        for t in range(40):
            _specs(env, t + 1)  # whoever resets in this step starts the same episode on both
            td["action"] = actions[t]
            out, td = env.step_and_maybe_reset(td)
            rollout.append(out)
        tds.append(td)
        outs.append(torch.stack(rollout))
    index, free = outs
    assert index["next", "done"].sum() >= N, "the rollout should contain resets"
    assert index["next", "terminated"].any() and index["next", "truncated"].any()
    torch.testing.assert_close(free["next", "reward"], index["next", "reward"], rtol=0, atol=1e-5)
    assert torch.equal(free["next", "done"], index["next", "done"])
    for key in tds[0]["obs"].keys():
        torch.testing.assert_close(free["next", "obs", key], index["next", "obs", key],
                                   rtol=0, atol=1e-4, equal_nan=True, msg=key)  # fmt: skip
    a, b = envs
    for name in ("clip_id", "start_frame", "episode_seed", "family", "level", "recovering"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    torch.testing.assert_close(a.sim.qpos, b.sim.qpos, rtol=0, atol=1e-5)
    assert a.episode_stats() == pytest.approx(b.episode_stats(), nan_ok=True)


@pytest.mark.slow
@pytest.mark.parametrize("stage", ["pretrain", "inject"])
def test_sync_free_step_reads_nothing_on_the_host(world, stage):
    """mjwarp on the warp CPU device: sampler, curriculum, recovery starts, pushes and resets
    run in every step, and no torch op reads a value back."""
    env = _env(world, stage, backend="mjwarp", sync_free=True)
    env.recovery.survival.fill_(1.0)  # recovery starts drawn at every reset
    env.sim.check_mask_values = False  # as on a GPU (the CPU default also checks mask values)
    td = env.reset()
    gen = torch.Generator().manual_seed(2)
    td["action"] = torch.zeros(N, robot.NUM_JOINTS)
    _, td = env.step_and_maybe_reset(td)  # lazily built constants are made once, here
    with HostReads() as reads:
        for _ in range(30):  # 0.3 s horizon: every env resets at least once
            td["action"] = 0.6 * torch.randn(N, robot.NUM_JOINTS, generator=gen)
            out, td = env.step_and_maybe_reset(td)
    assert reads.count == 0, reads.report()
    stats = env.episode_stats()
    assert stats["episode/count"] >= N
    assert stats["curriculum/recovery_fraction"] > 0.0
    assert torch.isfinite(td["obs", "proprio"]).all()


def test_host_reads_detector_counts_what_syncs():
    x = torch.arange(6.0)
    idx = torch.arange(1, 3)
    with HostReads() as reads:
        _ = x.sum() * 2  # no read
        bool((x > 2).any())
        x[x > 2]  # boolean indexing: nonzero
        float(x.max())
        x[x > 4] = 0.0  # boolean index_put
        x[idx] = 1.0  # long index_put: no read
        torch.where(x > 1, x, 0.0)  # no read
        torch.tensor([1.0, 2.0])  # from Python data: a host-to-device copy on a GPU
    assert reads.count == 5
    assert {op for op, _ in reads.sites} == {
        "_local_scalar_dense", "index", "index_put_", "torch.tensor"
    }  # fmt: skip
    assert torch.tensor is not None and "built" not in torch.tensor.__name__  # restored
    assert all("test_envs_sync_free.py" in site for _, site in reads.sites)
