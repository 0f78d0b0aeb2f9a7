"""Joystick locomotion by motion matching: the generated reference follows straight, sideways
and turning commands, never jumps at a clip switch, and a policy walks it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pgmt.joystick import CommandScript, FeedingPolicy, KeyCommands, joystick_setup, run_joystick
from pgmt.motion.builtin import builtin_clips
from pgmt.motion.config import MotionConfig
from pgmt.motion.matching import MatchDatabase, MotionMatcher, command_path
from pgmt.motion.process import g1_info

REPO = Path(__file__).resolve().parents[1]
STAGE1 = REPO / "benchmarks/runs/stage1/checkpoints/iter_0003077.pt"


@pytest.fixture(scope="module")
def db() -> MatchDatabase:
    clips = [c for c in builtin_clips(MotionConfig()) if c.tag == "locomotion"]
    return MatchDatabase.build(clips, g1_info().feet_ids)


def _generate(db, commands, frames_each: int, **kw):
    m = MotionMatcher(db, **kw)
    rows = [m.step(cmd) for cmd in commands for _ in range(frames_each)]
    pos = np.array([r[0] for r in rows])
    joints = np.array([r[2] for r in rows])
    return m, pos, joints


def _heading_velocity(m_heading: np.ndarray, pos: np.ndarray) -> np.ndarray:
    vel = np.diff(pos[:, :2], axis=0) / 0.02
    c, s = np.cos(m_heading[1:]), np.sin(m_heading[1:])
    return np.stack((c * vel[:, 0] + s * vel[:, 1], -s * vel[:, 0] + c * vel[:, 1]), -1)


@pytest.mark.parametrize("command", [(0.6, 0.0, 0.0), (0.9, 0.0, 0.0), (-0.4, 0.0, 0.0),
                                     (0.0, 0.3, 0.0)])  # fmt: skip
def test_a_straight_command_gives_its_speed(db, command):
    """Held for 6 s: from 2 s on the reference's mean heading-frame velocity is the command's
    within 0.05 m/s, and it does not turn."""
    m = MotionMatcher(db)
    pos, heading = [], []
    for _ in range(300):
        pos.append(m.step(command)[0])
        heading.append(m.heading)
    v = _heading_velocity(np.array(heading), np.array(pos))[100:].mean(0)
    assert np.hypot(*(v - command[:2])) < 0.05, v
    assert abs(heading[-1] - heading[100]) < 0.1


@pytest.mark.parametrize("command", [(0.6, 0.0, 0.4), (0.0, 0.0, 0.8), (0.6, 0.0, -0.4)])
def test_a_turn_command_turns(db, command):
    m = MotionMatcher(db)
    heading = []
    for _ in range(300):
        m.step(command)
        heading.append(m.heading)
    rate = (heading[-1] - heading[100]) / (199 * 0.02)
    assert rate == pytest.approx(command[2], abs=0.1)


def test_switches_are_inertialised(db):
    """Six commands one after another: many switches, and no joint moves more in one frame
    than the clips themselves do; with the blend off the switches jump."""
    cmds = [(0.6, 0, 0), (0, 0.3, 0), (0.9, 0, 0.3), (-0.4, 0, 0), (0, 0, 0.8), (0, 0, 0)]
    m, _, joints = _generate(db, cmds, 100)
    assert m.switches >= 10
    steps = np.abs(np.diff(db.joint_pos, axis=0))
    inside = np.ones(len(steps), dtype=bool)
    inside[np.unique(db.clip_end)[:-1]] = False  # not across one clip's end to the next clip
    own = steps[inside].max()
    assert np.abs(np.diff(joints, axis=0)).max() <= 1.2 * own
    _, _, raw = _generate(db, cmds, 100, halflife_s=1e-4)
    assert np.abs(np.diff(raw, axis=0)).max() > 1.5 * own


def test_command_path_and_database_round_trip(db, tmp_path):
    path = command_path(1.0, 0.0, 0.0, fps=50.0)
    np.testing.assert_allclose(path[:6], [0.2, 0, 0.4, 0, 0.6, 0], atol=1e-12)
    np.testing.assert_allclose(path[6:], [1, 0] * 3, atol=1e-12)
    quarter = command_path(0.0, 0.0, math.pi / 2 / 0.6, fps=50.0)  # 90 deg in 0.6 s
    np.testing.assert_allclose(quarter[10:12], [0.0, 1.0], atol=1e-12)
    back = MatchDatabase.load(db.save(tmp_path / "db.npz"))
    assert back.clip_names == db.clip_names and back.fps == db.fps
    for name in ("features", "scale", "frame", "clip_end", "joint_pos"):
        np.testing.assert_array_equal(getattr(back, name), getattr(db, name))


def test_command_scripts():
    s = CommandScript.parse("0:0.6,0,0; 4:0.6,0,0.4;8:0,0,0")
    assert s.at(3.99) == (0.6, 0.0, 0.0) and s.at(4.0) == (0.6, 0.0, 0.4)
    assert not s.settled(4.5) and s.settled(5.0)
    for bad, message in (("1:0.6,0,0", "start at 0"), ("0:0.6,0", "T:VX,VY,WZ"),
                         ("0:1,0,0;0:1,0,0", "increase"), ("nofile.json", "JSON list")):  # fmt: skip
        with pytest.raises(ValueError, match=message):
            CommandScript.parse(bad)


def test_a_policy_walks_the_commands(db):
    """The built-in stage-1 policy on 6 s of forward walking, then a left turn: it does not
    fall, the reference follows the commands and the robot the reference."""
    from pgmt.play import load_training_state

    script = CommandScript.parse("0:0.6,0,0;3:0.6,0,0.4")
    report = run_joystick(load_training_state(STAGE1), db, script, duration_s=6.0)
    assert not report.tracking.fell and report.tracking.steps == 300
    assert report.reference_speed_err_mps < 0.06 and report.reference_turn_err_radps < 0.06
    assert report.robot_speed_err_mps < 0.2 and report.robot_turn_err_radps < 0.15
    assert report.tracking.body_pos_error_m < 0.05
    assert "clip switches" in report.summary()


def test_a_route_on_a_terrain_tile(db):
    """``terrain=(family, level)``: the stage-2 env on that tile (the stage-1 policy reads no
    map), the robot spawned on it; an unknown level is refused by name."""
    from pgmt.play import load_training_state
    from pgmt.terrain.config import FAMILIES

    state = load_training_state(STAGE1)
    script = CommandScript.parse("0:0.6,0,0")
    env, *_ = joystick_setup(state, db, script, 0, ("slopes", 3))
    env.reset()
    info = env.episode_info()  # the episode is on that tile
    assert int(info["terrain_family"][0]) == FAMILIES.index("slopes")
    assert int(info["terrain_level"][0]) == 3 and env.elevation is not None
    report = run_joystick(state, db, script, duration_s=1.0, terrain=("slopes", 0))
    assert report.tracking.steps == 50 and not report.tracking.fell
    with pytest.raises(ValueError, match="levels 0..9"):
        run_joystick(state, db, CommandScript.parse("0:0.6,0,0"), 1.0, terrain=("stairs", 12))


def test_keys_steer_a_live_reference(db):
    """The viewer's keys without the viewer: presses change the command from then on (within
    limits); a policy fed through `FeedingPolicy` stands, then walks once 'up' is pressed."""
    import torch

    from pgmt.play import load_training_state
    from pgmt.stream.run import track

    keys = KeyCommands()
    for _ in range(20):
        keys.press(265)  # up
    assert keys.at(0.0) == (1.2, 0.0, 0.0)  # capped
    keys.press(32)
    keys.press(263), keys.press(44), keys.press(999)  # left, comma, nothing
    assert keys.at(1.0) == (0.0, 0.1, 0.2) and keys.changed_s == 0.0
    keys.press(32)

    env, policy, stream, source = joystick_setup(load_training_state(STAGE1), db, keys, 0, None)

    def press_up(k: int) -> bool:
        if k == 100:
            for _ in range(6):
                keys.press(265)
        return True

    record = track(env, FeedingPolicy(policy, env, source), 300, press_up)
    assert not record.fell and record.steps == 300
    one = torch.zeros(1, dtype=torch.long)

    def speed(frames: range) -> float:
        f = stream.read_frame(one.expand(len(frames)), torch.tensor(list(frames)))
        return float(f.body_lin_vel_w[:, 0, :2].norm(dim=-1).mean())

    assert speed(range(20, 100)) < 0.1
    assert speed(range(200, 300)) == pytest.approx(0.6, abs=0.1)
