"""TrackingEnv on the mujoco backend: specs, kinematic replay, partial resets, replayable
episodes, recovery starts, statistics and checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from pgmt import rotations as R
from pgmt.envs import EnvConfig, RandomizationConfig, TrackingEnv
from pgmt.envs import observations as ob
from pgmt.envs.recovery import RecoveryPool
from pgmt.motion.library import MotionLibrary
from pgmt.motion.process import process_clip
from pgmt.motion.testing import synthetic_raw_clip


@pytest.fixture(scope="module")
def motions() -> MotionLibrary:
    clips = [
        process_clip(synthetic_raw_clip(num_frames=400, name="walk", speed=0.4, yaw_rate=0.3,
                                        joint_amp=0.1)),
        process_clip(synthetic_raw_clip(num_frames=300, name="stand", speed=0.0, yaw_rate=0.0,
                                        joint_amp=0.05)),
    ]  # fmt: skip
    return MotionLibrary(clips)


def make_env(motions, n=4, **kw) -> TrackingEnv:
    kw.setdefault("randomization", RandomizationConfig(enabled=False))
    return TrackingEnv(EnvConfig(num_envs=n, **kw), motions)


def zero_actions(env, td):
    td["action"] = torch.zeros(env.cfg.num_envs, 29)
    return td


def test_specs_shapes_and_check_env_specs(motions):
    env = make_env(motions, n=3, randomization=RandomizationConfig())
    assert env.reward_groups == ("upper", "lower", "aux")
    td = env.reset()
    obs = td["obs"]
    assert obs["proprio"].shape == (3, 96) and obs["history"].shape == (3, 10, 96)
    assert obs["reference"].shape == (3, 5, 61) and "elevation" not in obs.keys()
    assert obs["privileged"].shape == (3, ob.privileged_layout(30)["dim"])
    assert env.reward_spec.shape == (3, 3)
    check_env_specs(env)


class KinematicSim:
    """Wraps a BatchedSim: ``step`` puts every world on the env's reference at the next frame."""

    def __init__(self, sim):
        self._sim = sim
        self.env = None

    def __getattr__(self, name):
        return getattr(self._sim, name)

    def step(self, targets):
        env = self.env
        frames = env.start_frame + env.step_count + 1
        ref = env.reference.read(env.clip_id, frames)
        n = targets.shape[0]
        qpos = torch.zeros(n, 36)
        qpos[:, :2] = ref.body_pos_w[:, 0, :2] + env.ref_offset_w[:, :2]
        qpos[:, 2] = ref.body_pos_w[:, 0, 2]
        qpos[:, 3:7] = ref.body_quat_w[:, 0]
        qpos[:, 7:] = ref.joint_pos
        qvel = torch.zeros(n, 35)
        qvel[:, :3] = ref.body_lin_vel_w[:, 0]
        qvel[:, 3:6] = R.quat_apply_inverse(ref.body_quat_w[:, 0], ref.body_ang_vel_w[:, 0])
        qvel[:, 6:] = ref.joint_vel
        self._sim.reset(torch.arange(n), qpos, qvel)


def test_kinematic_replay_is_near_perfect_and_never_terminates(motions):
    from pgmt.sim import build_scene, make_sim

    n = 4
    ksim = KinematicSim(make_sim("mujoco", build_scene(), n))
    env = TrackingEnv(EnvConfig(num_envs=n, randomization=RandomizationConfig(enabled=False)),
                      motions, sim=ksim)  # fmt: skip
    ksim.env = env
    env.set_episode_specs(torch.arange(n), torch.tensor([0, 0, 1, 1]),
                          torch.tensor([0, 100, 0, 50]), torch.arange(n))  # fmt: skip
    td = env.reset()
    values = []
    for _ in range(150):  # 3 s
        td = zero_actions(env, td)
        out, td = env.step_and_maybe_reset(td)
        assert not out["next", "done"].any()
        state = env._read_state(action=torch.zeros(n, 29))
        _, terms = env.rewards.compute(state)
        values.append(terms)
    for name in ["upper_link_pos", "upper_link_ori", "lower_ta_link_pos", "lower_ta_link_ori",
                 "upper_joint_pos", "lower_ta_joint_pos", "upper_joint_vel", "lower_joint_vel",
                 "root_ori", "floating_anchor_pos", "corrected_root_vel"]:  # fmt: skip
        v = torch.stack([t[name] for t in values])
        assert float(v.min()) > 0.999, (name, float(v.min()))
    for name in ["upper_link_lin_vel", "upper_link_ang_vel", "lower_link_lin_vel",
                 "lower_link_ang_vel"]:  # fmt: skip
        # the clip's finite-difference velocities vs the simulator's exact ones
        v = torch.stack([t[name] for t in values])
        assert float(v.mean()) > 0.95, (name, float(v.mean()))
    # upright replay of walking/standing: only feet touch the ground
    for name in ("undesired_contact", "head_torso_impact"):
        assert float(torch.stack([t[name] for t in values]).abs().max()) == 0.0, name
    # perfect tracking: the observation's orientation part is the identity
    torch.testing.assert_close(td["obs", "proprio"][:, :6],
                               torch.tensor([[1.0, 0, 0, 0, 1, 0]]).expand(n, 6), atol=1e-4, rtol=0)  # fmt: skip


def test_contact_terms_read_the_sims_body_forces(motions):
    """A robot put on its back: the state carries the simulator's per-body ground forces and the
    undesired-contact / head-torso terms count and square them (pelvis, torso carry load)."""
    n = 2
    env = make_env(motions, n=n)
    env.reset()
    qpos, qvel = env.sim.qpos.clone(), torch.zeros(n, 35)
    qpos[:, :3] = torch.tensor([0.0, 0.0, 0.13])
    qpos[:, 3:7] = torch.tensor([2**-0.5, 0.0, -(2**-0.5), 0.0])  # -90 deg about y: on its back
    env.sim.reset(torch.arange(n), qpos, qvel)
    for _ in range(50):
        env.sim.step(qpos[:, 7:].contiguous())
    state = env._read_state(action=torch.zeros(n, 29))
    force = env.sim.body_contact_force_w
    assert torch.equal(state.body_contact_force_w, force)
    norm = force.norm(dim=-1)  # [N, B]
    lay = env.layout
    pelvis_torso = norm[:, lay.impact_bodies]
    assert float(pelvis_torso.sum(-1).min()) > 50.0  # lying on pelvis/torso
    _, terms = env.rewards.compute(state)
    expected_count = (norm[:, lay.undesired_contact_bodies] > 1.0).sum(-1).float()
    assert float(expected_count.min()) >= 2.0
    torch.testing.assert_close(terms["undesired_contact"], expected_count)
    torch.testing.assert_close(terms["head_torso_impact"], pelvis_torso.square().sum(-1))


def test_partial_reset_touches_only_reset_worlds(motions):
    env = make_env(motions, n=4)
    td = env.reset()
    for _ in range(5):
        out, td = env.step_and_maybe_reset(zero_actions(env, td))
    qpos_before = env.sim.qpos.clone()
    hist_before = env.history.buf.clone()
    step_before = env.step_count.clone()
    mask = torch.tensor([False, True, False, True]).unsqueeze(-1)
    td_r = env._reset(TensorDict({"_reset": mask}, batch_size=[4]))  # the env's own output
    keep = torch.tensor([0, 2])
    assert torch.equal(env.sim.qpos[keep], qpos_before[keep])
    assert torch.equal(env.history.buf[keep], hist_before[keep])
    assert torch.equal(env.step_count[keep], step_before[keep])
    assert (env.step_count[[1, 3]] == 0).all()
    torch.testing.assert_close(td_r["obs", "proprio"][keep], td["obs", "proprio"][keep])
    assert not torch.equal(env.sim.qpos[[1, 3]], qpos_before[[1, 3]])


def _run_spec(motions, n, slot, spec, actions_fn, other_actions_seed, steps):
    """Run one spec'd episode in ``slot`` of an ``n``-env batch; the other envs act randomly.

    Returns the slot's observations until its episode ends, its done step and its draws."""
    rz = RandomizationConfig(push_interval_s=(0.2, 0.4))  # pushes early in the episode
    env = make_env(motions, n=n, randomization=rz)
    env.set_episode_specs(torch.tensor([slot]), *[torch.tensor([v]) for v in spec])
    td = env.reset()
    g = torch.Generator().manual_seed(other_actions_seed)
    draws = {k: v[slot].clone() for k, v in (
        ("friction", env.friction), ("delay", env.action_delay),
        ("bias", env.encoder_bias), ("push", env.push_interval))}  # fmt: skip
    obs, end = [td["obs", "proprio"][slot].clone()], None
    for t in range(steps):
        a = torch.randn(n, 29, generator=g) * 0.3
        a[slot] = actions_fn(t)
        td["action"] = a
        out, td = env.step_and_maybe_reset(td)
        nxt = out["next"]
        obs.append(torch.cat([nxt["obs", "proprio"][slot], nxt["obs", "privileged"][slot],
                              nxt["obs", "reference"][slot].flatten(), nxt["reward"][slot]]))  # fmt: skip
        if nxt["done"][slot].any():
            end = t
            break
    return obs, end, draws


def test_episode_spec_replays_identically_in_any_slot_and_batch(motions):
    spec = (1, 20, 12345)  # clip, start frame, episode seed

    def act(t):
        return torch.full((29,), 0.05 * np.sin(0.1 * t), dtype=torch.float32)

    a, end_a, da = _run_spec(motions, 4, 2, spec, act, other_actions_seed=0, steps=60)
    b, end_b, db = _run_spec(motions, 3, 0, spec, act, other_actions_seed=7, steps=60)
    assert end_a == end_b
    assert len(a) == len(b) > 15  # past the first push (10-20 steps)
    for x, y in zip(a, b, strict=True):  # bit-identical (the final next-obs is NaN: auto-reset)
        torch.testing.assert_close(x, y, rtol=0, atol=0, equal_nan=True)
    # the episode's randomisation does not depend on the policy: other actions, same draws
    c, _, dc = _run_spec(motions, 3, 1, spec, lambda t: torch.full((29,), 0.2), 3, steps=5)
    for k in da:
        assert torch.equal(da[k], db[k]) and torch.equal(da[k], dc[k]), k
    assert float(da["friction"]) != 1.0  # randomisation was on
    assert not torch.equal(c[3], a[3])  # ... and the other policy did act differently


def test_episode_stats_and_state_dict(motions):
    env = make_env(motions, n=4, terminations=__import__("pgmt.envs", fromlist=["x"])
                   .TerminationConfig(horizon_s=0.2))  # fmt: skip
    td = env.reset()
    for _ in range(12):
        out, td = env.step_and_maybe_reset(zero_actions(env, td))
    stats = env.episode_stats()
    for key in ("episode/length_mean", "episode/timeout_rate", "episode/return/upper",
                "episode/return/lower", "episode/return/aux", "curriculum/terrain_level_mean",
                "curriculum/recovery_fraction"):  # fmt: skip
        assert key in stats
    assert stats["episode/length_mean"] == pytest.approx(10.0)  # 0.2 s at 50 Hz
    assert stats["episode/timeout_rate"] == pytest.approx(1.0)
    assert stats["episode/return/upper"] > 0
    # the 4 episodes timed out together (survival 1 each): one EMA step of 0.05 from 0
    assert stats["curriculum/recovery_survival"] == pytest.approx(env.cfg.recovery.ema * 1.0)
    assert env.episode_stats()["episode/count"] == 0.0  # since the last call
    sd = env.state_dict()
    env2 = make_env(motions, n=4)
    env2.load_state_dict(sd)
    assert torch.equal(env2.sampler.failure_ema, env.sampler.failure_ema)
    assert torch.equal(env2.episode_index, env.episode_index)
    with pytest.raises(ValueError, match="for 4 envs, this env has 2: resume with num_envs=4"):
        make_env(motions, n=2).load_state_dict(sd)


def test_recovery_starts_from_pool(motions, tmp_path):
    from pgmt.envs.recovery import build_recovery_pool

    pool = build_recovery_pool(num_worlds=8, rounds=1, duration_s=1.5, seed=0)
    assert len(pool) >= 4
    assert (pool.qpos[:, 2] < 0.45).all()
    path = pool.save(tmp_path / "pool.npz")
    loaded = RecoveryPool.load(path)
    assert torch.equal(loaded.qpos, pool.qpos)
    env = TrackingEnv(EnvConfig(num_envs=6, randomization=RandomizationConfig(enabled=False)),
                      motions, recovery_pool=loaded)  # fmt: skip
    env.recovery.survival.fill_(1.0)  # full survival -> max_fraction
    env.cfg.recovery.max_fraction = 1.0
    td = env.reset()
    assert env.recovering.all()
    assert (env.sim.qpos[:, 2] < 0.5).all()
    for _ in range(10):  # grace period: no failure terminations while getting up
        out, td = env.step_and_maybe_reset(zero_actions(env, td))
        assert not out["next", "terminated"].any()
    assert env.episode_stats()["curriculum/recovery_fraction"] == 1.0


def test_recovery_schedule_ramps_between_its_survival_bounds():
    """The pool share is 0 up to ``survival_start``, linear to ``max_fraction`` at
    ``survival_full`` and flat after it; the default opens at the survival the LAFAN1 stage-1
    policy reached (0.34 after 90 GPU-minutes), which the old start of 0.5 never did."""
    from pgmt.envs import RecoveryConfig
    from pgmt.envs.recovery import RecoverySchedule

    sched = RecoverySchedule(RecoveryConfig(max_fraction=0.2, survival_start=0.2,
                                            survival_full=0.6), "cpu")  # fmt: skip
    for survival, share in ((0.0, 0.0), (0.2, 0.0), (0.3, 0.05), (0.5, 0.15), (0.6, 0.2),
                            (1.0, 0.2)):  # fmt: skip
        sched.survival.fill_(survival)
        assert float(sched.fraction) == pytest.approx(share, abs=1e-7), survival
    default = RecoverySchedule(RecoveryConfig(), "cpu")
    default.survival.fill_(0.34)
    assert float(default.fraction) > 0.05
    with pytest.raises(ValueError, match="must exceed"):
        RecoverySchedule(RecoveryConfig(survival_start=0.6, survival_full=0.6), "cpu")


def test_recovery_pool_cli_and_env_bench(tmp_path, capsys):
    import argparse
    import json

    from pgmt.bench import env as bench_env
    from pgmt.envs.__main__ import main

    out = tmp_path / "pool.npz"
    assert main(["recovery-pool", "--out", str(out), "--worlds", "4", "--rounds", "1",
                 "--duration", "1.0"]) == 0  # fmt: skip
    pool = RecoveryPool.load(out)
    assert len(pool) >= 1 and pool.qvel.shape[1] == 35
    parser = argparse.ArgumentParser()
    bench_env.add_arguments(parser)
    args = parser.parse_args(["--worlds", "2", "--steps", "3", "--repeats", "1", "--warmup", "1",
                              "--json"])  # fmt: skip
    capsys.readouterr()
    assert bench_env.run(args) == 0
    result = json.loads(capsys.readouterr().out)
    for key in ("env_steps_per_s", "sim_env_steps_per_s", "ratio"):
        assert result[key] > 0


@pytest.mark.slow
def test_kinematic_replay_of_every_builtin_clip():
    """All built-in clips, replayed kinematically from their first frame: no tracking failure."""
    from pgmt.sim import build_scene, make_sim

    lib = MotionLibrary.from_config()
    n = lib.num_clips
    ksim = KinematicSim(make_sim("mujoco", build_scene(), n))
    cfg = EnvConfig(num_envs=n, randomization=RandomizationConfig(enabled=False))
    env = TrackingEnv(cfg, lib, sim=ksim)
    ksim.env = env
    env.set_episode_specs(torch.arange(n), torch.arange(n), torch.zeros(n), torch.arange(n))
    td = env.reset()
    worst = {}
    for _ in range(100):  # 2 s
        out, td = env.step_and_maybe_reset(zero_actions(env, td))
        assert not out["next", "terminated"].any()
        _, terms = env.rewards.compute(env._read_state(action=torch.zeros(n, 29)))
        for k, v in terms.items():
            worst[k] = min(worst.get(k, 1.0), float(v.min()))
    for name in ("upper_link_pos", "lower_ta_link_ori", "upper_joint_pos", "root_ori",
                 "floating_anchor_pos", "corrected_root_vel", "upper_link_lin_vel"):  # fmt: skip
        assert worst[name] > 0.95, (name, worst[name])


@pytest.mark.parametrize("test", ["anchor_height", "ee_height"])
def test_ended_by_names_the_failure_test_that_ended_the_episode(motions, test):
    """A threshold no robot meets (1 µm) with the others out of reach: every env ends at its
    first step, by that test alone, and `ended_by` says so; a step that ends nothing clears
    it."""
    from pgmt.envs.config import TerminationConfig
    from pgmt.envs.terminations import END_REASONS

    far = {"anchor_height": 10.0, "anchor_ori": 10.0, "ee_height": 10.0}
    env = make_env(motions, n=3, terminations=TerminationConfig(**{**far, test: 1e-6}))
    td = zero_actions(env, env.reset())
    out, td = env.step_and_maybe_reset(td)
    assert out["next", "terminated"].all()
    expect = torch.tensor([r == test for r in END_REASONS]).expand(3, -1)
    assert torch.equal(env.ended_by, expect)
    env.cfg.terminations = TerminationConfig(**far)  # nothing can end now
    out, td = env.step_and_maybe_reset(zero_actions(env, td))
    assert not out["next", "terminated"].any() and not env.ended_by.any()
