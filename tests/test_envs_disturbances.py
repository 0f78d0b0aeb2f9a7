"""Pushes during evaluation: the simulator's held body force against C MuJoCo, the env's force
schedule against the push spec, and the batched recovery time against the one-episode rule."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch

from pgmt import robot
from pgmt import rotations as R
from pgmt.envs import EnvConfig, RandomizationConfig, TrackingEnv
from pgmt.eval.recovery import PushRecovery
from pgmt.motion.library import MotionLibrary
from pgmt.motion.process import process_clip
from pgmt.motion.testing import synthetic_raw_clip
from pgmt.pushes import Push, recovery_s
from pgmt.sim import build_scene, default_state, make_sim


def test_a_held_body_force_moves_the_world_as_c_mujoco_does():
    """600 N on the pelvis of world 1 (of 2) for one control step: both worlds' states equal C
    MuJoCo's (xfrc_applied set by hand in world 1 only); a reset world is free of it again."""
    model = build_scene(None)
    sim = make_sim("mujoco", model, 2, device="cpu", decimation=4)
    qpos, qvel = default_state(2)
    sim.reset(torch.arange(2), qpos, qvel)
    force = torch.zeros(2, robot.NUM_BODIES, 3)
    force[1, 0] = torch.tensor([600.0, -200.0, 0.0])
    sim.set_body_force(force)
    targets = torch.as_tensor(robot.DEFAULT_JOINT_POS, dtype=torch.float32).expand(2, -1)
    sim.step(targets)
    unforced_first_step = sim.qvel[0].clone()
    for world in (0, 1):
        data = mujoco.MjData(model)
        data.qpos[:] = qpos[world].double().numpy()
        data.qvel[:] = qvel[world].double().numpy()
        data.ctrl[sim.layout.actuator_of_joint] = targets[world].double().numpy()
        if world == 1:
            data.xfrc_applied[sim.layout.body_ids[0], :3] = [600.0, -200.0, 0.0]
        for _ in range(4):
            mujoco.mj_step(model, data)
        np.testing.assert_allclose(sim.qvel[world].numpy(), data.qvel, atol=1e-5)
    assert float(sim.qvel[1, 0]) > float(sim.qvel[0, 0]) + 0.05  # the pushed one moved
    sim.reset(torch.tensor([1]), qpos[1:], qvel[1:])
    sim.step(targets)  # world 1's first step again, now without the force
    np.testing.assert_allclose(sim.qvel[1].numpy(), unforced_first_step.numpy(), atol=1e-9)


@pytest.fixture(scope="module")
def motions():
    clip = process_clip(synthetic_raw_clip(num_frames=300, name="walk", speed=0.3, yaw_rate=0.4,
                                           joint_amp=0.05))  # fmt: skip
    return MotionLibrary([clip])


def test_the_env_pushes_every_episode_as_the_spec_says(motions, monkeypatch):
    """A 30 N s push 90° left of the heading at 0.2 s: 300 N on the pelvis in episode steps
    11-15 (0.1 s at 50 Hz), along the heading of step 11 turned 90°, nothing else; the next
    episode gets it at its own step 11."""
    cfg = EnvConfig(num_envs=2, adaptive_sampling=False,
                    randomization=RandomizationConfig(enabled=False))  # fmt: skip
    env = TrackingEnv(cfg, motions)
    env.set_disturbances([Push("pelvis", 30.0, at_s=0.2, direction_deg=90.0)])
    seen = []
    original = env.sim.set_body_force
    monkeypatch.setattr(env.sim, "set_body_force", lambda f: (seen.append(
        (env.step_count.clone(), env.sim.qpos[:, 3:7].clone(), f.clone())), original(f))[1])
    td = env.reset()
    for _ in range(20):
        td["action"] = torch.zeros(2, robot.NUM_JOINTS)
        _, td = env.step_and_maybe_reset(td)
    for count, quat, f in seen:
        step = int(count[0]) + 1  # the step being taken
        others = f.clone()
        others[:, 0] = 0.0
        assert not others.any()  # only the pelvis
        if 11 <= step <= 15:
            if step == 11:
                yaw = R.yaw_from_quat(quat) + math.pi / 2
            want = 300.0 * torch.stack((torch.cos(yaw), torch.sin(yaw), torch.zeros(2)), -1)
            torch.testing.assert_close(f[:, 0], want)
        else:
            assert not f.any(), step
    assert sorted({int(c[0]) + 1 for c, _, f in seen if f.any()}) == [11, 12, 13, 14, 15]
    # a new episode (the specs's reset) is pushed at its own step 11
    seen.clear()
    env.reset()
    for _ in range(12):
        td["action"] = torch.zeros(2, robot.NUM_JOINTS)
        _, td = env.step_and_maybe_reset(td)
    assert [int(c[0]) + 1 for c, _, f in seen if f.any()] == [11, 12]
    env.set_disturbances([])
    assert env.disturbances is None


def test_batched_recovery_follows_the_one_episode_rule():
    rng = np.random.default_rng(0)
    dt, push = 0.02, Push("pelvis", 20.0, at_s=1.2)
    n, steps = 64, 200
    err = 0.03 + 0.01 * rng.random((n, steps))
    first = push.steps(dt).start
    bump = rng.integers(0, 80, n)  # each episode's error stays high this many steps after
    for i in range(n):
        err[i, first - 1 : first - 1 + 5 + bump[i]] += 0.2
    lengths = rng.integers(first + 20, steps + 1, n)  # episodes end early, some mid-bump
    rec = PushRecovery(push, dt, n, "cpu")
    for t in range(1, steps + 1):
        active = torch.as_tensor(t <= lengths)
        rec.update(t, active, torch.as_tensor(err[:, t - 1]))
    got = rec.finish()
    for i in range(n):
        want = recovery_s(push, list(err[i, : lengths[i]]), dt)
        if want is None:
            assert math.isnan(got[i])
        else:
            assert got[i] == pytest.approx(want)
    assert np.isnan(got).any() and not np.isnan(got).all()
