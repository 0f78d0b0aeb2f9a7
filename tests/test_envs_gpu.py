"""TrackingEnv on CUDA (mjwarp): an env step never synchronises with the host.

Checked two ways over steps with resets, pushes, recovery starts, sampler and curriculum updates:
torch's CUDA sync debug mode set to ``error`` (any synchronising call raises) and
`pgmt.hostsync.HostReads` (no op reads a tensor value back).
"""

from __future__ import annotations

import pytest
import torch

from pgmt import robot
from pgmt.envs import EnvConfig, RandomizationConfig, TrackingEnv
from pgmt.envs.config import TerminationConfig
from pgmt.hostsync import HostReads, no_cuda_sync
from pgmt.motion.library import MotionLibrary
from pgmt.terrain import TerrainConfig, generate_terrain
from rollout_gaps import rollout_disagreements, rollout_summary

pytestmark = [
    pytest.mark.gpu,
    pytest.mark.slow,
    pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA"),
]

N = 512


@pytest.mark.parametrize("graphs", [False, True])
@pytest.mark.parametrize("stage", ["pretrain", "inject"])
def test_cuda_env_step_has_no_host_sync(stage, graphs):
    dev = torch.device("cuda")
    terrain = generate_terrain(TerrainConfig(), seed=0) if stage == "inject" else None
    cfg = EnvConfig(
        num_envs=N, stage=stage, backend="mjwarp", device="cuda", cuda_graphs=graphs,
        randomization=RandomizationConfig(push_interval_s=(0.04, 0.1)),
        terminations=TerminationConfig(horizon_s=0.3),
    )  # fmt: skip
    from pgmt.envs.recovery import RecoveryPool, build_recovery_pool

    cpu_pool = build_recovery_pool(num_worlds=32, rounds=1, duration_s=2.0)
    pool = RecoveryPool(cpu_pool.qpos.to(dev), cpu_pool.qvel.to(dev))
    env = TrackingEnv(cfg, MotionLibrary.from_config(device="cuda"), terrain=terrain,
                      recovery_pool=pool)  # fmt: skip
    assert env.sync_free
    env.recovery.survival.fill_(1.0)
    td = env.reset()
    for _ in range(3):  # warm-up (lazy allocations, first kernel launches)
        td["action"] = torch.zeros(N, robot.NUM_JOINTS, device=dev)
        _, td = env.step_and_maybe_reset(td)
    torch.cuda.synchronize()
    with HostReads() as reads, no_cuda_sync(dev):
        for _ in range(30):
            td["action"] = 0.5 * torch.randn(N, robot.NUM_JOINTS, device=dev)
            _, td = env.step_and_maybe_reset(td)
    assert reads.count == 0, reads.report()
    assert (env._graphs is not None) == graphs
    stats = env.episode_stats()
    assert stats["episode/count"] >= N
    assert stats["curriculum/recovery_fraction"] > 0.0
    assert torch.isfinite(td["obs", "proprio"]).all()


def _specs(env: TrackingEnv, ids: torch.Tensor, round_: int) -> None:
    clips = ids % env.motions.num_clips
    env.set_episode_specs(ids, clips, (3 * ids + round_) % 50, 1000 * round_ + ids)


@pytest.mark.parametrize("compiled", [False, True])
def test_cuda_graph_step_equals_the_eager_step(compiled):
    """Every episode fixed by a spec (no generator draw matters): the graph-replayed step
    (with ``compiled``: its rewards and observations compiled by ``env.compile``) gives the
    eager step's rollout, resets included, by the rules of `rollout_gaps`: tightly on the
    first replay and at every restart, and within the drift physics allows elsewhere (two
    eager runs calibrate it). A failure prints every gap's per-step profile."""
    dev = torch.device("cuda")
    n = 64
    lib = MotionLibrary.from_config(device="cuda")
    gen = torch.Generator(device="cuda").manual_seed(3)
    actions = 0.5 * torch.randn(40, n, robot.NUM_JOINTS, device=dev, generator=gen)
    ids = torch.arange(n, device=dev)
    rollouts, envs = [], []
    for graphs in (False, False, True):
        cfg = EnvConfig(num_envs=n, backend="mjwarp", device="cuda", cuda_graphs=graphs,
                        compile=graphs and compiled,
                        terminations=TerminationConfig(horizon_s=0.3))  # fmt: skip
        env = TrackingEnv(cfg, lib)
        envs.append(env)
        _specs(env, ids, 0)
        td = env.reset()
        outs, states = [], []
        for t in range(40):
            _specs(env, ids, t + 1)
            td["action"] = actions[t]
            out, td = env.step_and_maybe_reset(td)
            outs.append(out["next"])
            states.append(torch.cat((env.sim.qpos, env.sim.qvel), -1))  # after the resets
        steps = torch.stack(outs)
        rollouts.append({"done": steps["done"].squeeze(-1), "state": torch.stack(states),
                         "reward": steps["reward"], **steps["obs"].to_dict()})  # fmt: skip
    assert envs[2]._graphs is not None and envs[0]._graphs is None
    assert (envs[2]._compiled is not None) == compiled
    eager, eager2, graphed = rollouts
    assert eager["done"].sum() >= n
    fields = ("reward", "proprio", "history", "privileged", "reference")
    # printed for the record: pytest shows it with -rP (call.sh passes -raP)
    print(rollout_summary(eager, eager2, graphed, fields))
    found = rollout_disagreements(eager, eager2, graphed, fields)
    assert not found, "\n".join(found)
