"""Pushes in the sim-to-sim loop (`pgmt.sim2sim.pushes`): the impulse a push delivers (checked
against the robot's momentum with gravity and ground taken away), the recovery time by hand,
and the sweep command."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from pgmt import robot
from pgmt.pushes import Push, recovery_s
from pgmt.sim2sim.pushes import PushSchedule
from pgmt.sim2sim.world import World, build_model, load_spec

pytest.importorskip("onnxruntime")


def test_parse_and_bad_pushes():
    assert Push.parse("pelvis:30@2") == Push("pelvis", 30.0, 2.0, 0.0)
    assert Push.parse("torso_link:20@1.5:90") == Push("torso_link", 20.0, 1.5, 90.0)
    for text, words in (("pelvis:30", "BODY:IMPULSE@TIME"), ("tail:3@1", "BODY_NAMES"),
                        ("pelvis:-3@1", ">= 0")):  # fmt: skip
        with pytest.raises(ValueError, match=words):
            Push.parse(text)
    assert list(Push("pelvis", 1.0, 1.0).steps(0.02)) == [51, 52, 53, 54, 55]


def test_a_push_delivers_its_impulse():
    """In the air without gravity only the push changes the robot's momentum: by the impulse,
    in the direction from the heading the robot had. Integrated with RK4, which conserves
    momentum under the servos' internal torques (the MJCF's implicitfast, which damps them
    implicitly in joint space, is off by ~2% while the arms swing)."""
    model = build_model(load_spec(None))
    model.opt.gravity[:] = 0.0
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    world = World(model, robot.CONTROL_DECIMATION, robot.KP, robot.KD, robot.EFFORT_LIMIT)
    yaw = 0.7
    qpos = np.concatenate(([0.0, 0.0, 5.0, np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)],
                           robot.DEFAULT_JOINT_POS))  # fmt: skip
    world.reset(qpos, np.zeros(35))
    dt = robot.CONTROL_DECIMATION * model.opt.timestep
    push = Push("left_wrist_yaw_link", 12.0, 0.0, direction_deg=90.0, duration_s=0.1)
    schedule = PushSchedule([push], world, dt)
    for t in range(1, 11):
        schedule.apply(t)
        world.step(robot.DEFAULT_JOINT_POS)
    mujoco.mj_subtreeVel(model, world.data)
    mass = model.body_subtreemass[0]
    momentum = mass * world.data.subtree_linvel[0]
    angle = yaw + np.pi / 2
    np.testing.assert_allclose(momentum, 12.0 * np.array([np.cos(angle), np.sin(angle), 0.0]),
                               atol=1e-3)  # fmt: skip


def test_recovery_time_by_hand():
    dt = 0.1
    push = Push("pelvis", 10.0, at_s=1.0, duration_s=0.2)  # steps 11 and 12
    errors = [0.05] * 10 + [0.2, 0.3, 0.2, 0.1, 0.06, 0.05]  # back within 0.02 m at step 15
    assert recovery_s(push, errors, dt) == pytest.approx((15 - 11) * dt)
    assert recovery_s(push, errors[:14], dt) is None  # the episode ended first
    assert recovery_s(Push("pelvis", 1.0, at_s=0.0), errors, dt) is None  # nothing before


@pytest.fixture(scope="module")
def policy_and_clip(tmp_path_factory):
    from pgmt.export import export_checkpoint
    from pgmt.motion import builtin_clips
    from pgmt.motion.formats import write_holosoma_npz
    from test_sim2sim import CHECKPOINTS

    if not CHECKPOINTS["pretrain"].is_file():
        pytest.skip("the committed stage-1 checkpoint is not in this checkout")
    out = tmp_path_factory.mktemp("pushes")
    policy = export_checkpoint(CHECKPOINTS["pretrain"], out / "p.onnx", check_samples=0)
    clip = next(c for c in builtin_clips() if c.name == "walk")
    write_holosoma_npz(out / "walk.npz", clip.fps, clip.body_pos_w[:, 0], clip.body_quat_w[:, 0],
                       clip.joint_pos, clip.joint_vel)  # fmt: skip
    return policy.onnx_path, out / "walk.npz", out


def test_the_sweep_table(policy_and_clip, capsys):
    import json

    from pgmt.sim2sim.disturb import main

    policy, clip, out = policy_and_clip
    table = out / "table.json"
    rc = main([str(policy), "--motion", str(clip), "--impulses", "0,200", "--directions", "0,180",
               "--duration", "4", "--out", str(table)])  # fmt: skip
    assert rc == 0
    rows = json.loads(table.read_text())["rows"]
    assert [(r["impulse_ns"], r["episodes"]) for r in rows] == [(0.0, 2), (200.0, 2)]
    assert rows[0]["survived"] == 2 and rows[0]["recovery_s_median"] == pytest.approx(0.1)
    assert rows[1]["survived"] == 0  # ~6 m/s of the robot's momentum: it falls
    assert "| 200 | 0/2 | - |" in capsys.readouterr().out
