"""The built-in motion set: generation, caching, tags and plausibility."""

from __future__ import annotations

import numpy as np
import pytest

from pgmt.motion.builtin import builtin_clips, builtin_key, builtin_names, generate_plan
from pgmt.motion.builtin.checks import penetration, plausibility
from pgmt.motion.builtin.ik import LegIK
from pgmt.motion.config import MotionConfig
from pgmt.motion.library import MotionLibrary, load_dataset
from pgmt.motion.process import g1_info
from pgmt.robot import DEFAULT_ROOT_HEIGHT


@pytest.fixture(scope="module")
def cfg(tmp_path_factory):
    return MotionConfig(cache_dir=str(tmp_path_factory.mktemp("cache")))


@pytest.fixture(scope="module")
def clips(cfg):
    return builtin_clips(cfg)


def test_set_covers_the_behaviours(clips):
    tags = {c.tag for c in clips}
    assert {"locomotion", "standing", "upper_body", "dynamic", "ground"} <= tags
    names = [c.name for c in clips]
    assert names == list(builtin_names())
    loco = [c for c in clips if c.tag == "locomotion"]
    assert len(loco) >= 8
    # several speeds and headings, with turns
    speeds, headings, turns = set(), set(), 0
    for c in loco:
        v = c.body_lin_vel_w[:, 0, :2]
        peak = np.linalg.norm(v, axis=1).max()
        speeds.add(round(float(peak), 1))
        yaw = np.arctan2(
            *(
                2
                * np.array(
                    [
                        c.body_quat_w[:, 0, 0] * c.body_quat_w[:, 0, 3],
                        0.5 - c.body_quat_w[:, 0, 3] ** 2,
                    ]
                )
            )[[0, 1]]
        )
        turns += abs(yaw[-1] - yaw[0]) > 0.5
        disp = c.body_pos_w[-1, 0, :2] - c.body_pos_w[0, 0, :2]
        if np.linalg.norm(disp) > 0.3:
            headings.add(round(float(np.degrees(np.arctan2(disp[1], disp[0]))) / 45))
    assert len(speeds) >= 4 and turns >= 3 and len(headings) >= 4


@pytest.mark.parametrize("name", builtin_names())
def test_clip_is_plausible(clips, name):
    info = g1_info()
    clip = next(c for c in clips if c.name == name)
    p = plausibility(clip, info, stance=generate_plan(name, info).stance)
    assert p.stance_foot_speed_mps < 0.02, p
    assert p.stance_foot_sink_m < 0.005, p
    assert p.joint_limit_excess_rad < 1e-5, p
    lo, hi = p.root_height_range_m
    assert 0.45 < lo and hi < 1.0, p
    assert abs(clip.body_pos_w[0, 0, 2] - DEFAULT_ROOT_HEIGHT) < 0.03  # starts standing
    assert clip.contacts[0].all() and clip.contacts[-1].all()  # starts and ends on both feet
    assert not clip.warnings
    assert np.isfinite(clip.body_ang_vel_w).all()


@pytest.mark.parametrize("name", ["walk", "side_step_left", "jump_forward", "front_kick"])
def test_contact_rule_matches_the_planned_stance(clips, name):
    plan = generate_plan(name)
    clip = next(c for c in clips if c.name == name)
    agree = (clip.contacts == plan.stance).mean()
    assert agree > 0.93, agree


def test_no_self_or_floor_penetration(clips):
    for clip in clips:
        p = penetration(clip, stride=4)
        assert p.self_depth_m < 0.01, (clip.name, p)
        assert p.floor_depth_m < 0.01, (clip.name, p)


def test_penetration_check_finds_an_arm_through_the_torso(clips):
    import dataclasses

    from pgmt.robot import JOINT_NAMES

    clip = next(c for c in clips if c.name == "stand_idle")
    jp = clip.joint_pos.copy()
    jp[:, JOINT_NAMES.index("left_shoulder_roll_joint")] = -1.5  # arm swung into the body
    jp[:, JOINT_NAMES.index("left_elbow_joint")] = 0.0
    bad = dataclasses.replace(clip, joint_pos=jp)
    p = penetration(bad, stride=50)
    assert p.self_depth_m > 0.01 and "left" in " ".join(p.self_pair)
    sunk = dataclasses.replace(
        clip, body_pos_w=clip.body_pos_w - np.array([0, 0, 0.03], np.float32)
    )
    assert penetration(sunk, stride=50).floor_depth_m > 0.02


def test_kneel_touches_down_on_knee_and_toes(clips):
    from pgmt.motion.builtin.moves import TOE_POINT_B

    info = g1_info()
    clip = next(c for c in clips if c.name == "kneel_and_rise")
    assert clip.tag == "ground"
    knee = info.body_names.index("right_knee_link")
    t = np.arange(clip.num_frames) / clip.fps
    kneeling = (t > 3.3) & (t < 4.5)
    np.testing.assert_allclose(clip.body_pos_w[kneeling, knee, 2], 0.045, atol=0.01)
    assert clip.body_pos_w[:, 0, 2].min() < 0.55
    # the rear toe pivots in place while on the ground (no sliding) and counts as contact
    on_toes = (t > 1.7) & (t < 5.7)
    foot = info.feet_ids[1]
    q = clip.body_quat_w[on_toes, foot].astype(np.float64)
    import torch

    from pgmt import rotations as rot

    toe = (
        clip.body_pos_w[on_toes, foot]
        + rot.quat_apply(
            torch.from_numpy(q), torch.from_numpy(TOE_POINT_B).expand(len(q), 3)
        ).numpy()
    )
    assert np.ptp(toe, axis=0).max() < 0.01
    assert clip.contacts[on_toes, 1].mean() > 0.95


def test_dynamic_clips_leave_the_ground(clips):
    for name in ("jump_vertical", "jump_forward", "jump_turn", "hops"):
        c = next(c for c in clips if c.name == name)
        flight = ~c.contacts.any(axis=1)
        assert flight.sum() / c.fps >= 0.2, name
        assert c.body_pos_w[:, 0, 2].max() > DEFAULT_ROOT_HEIGHT + 0.05


def test_ik_reaches_targets():
    info = g1_info()
    plan = generate_plan("walk_fast", info)
    _, resid = LegIK(info).solve(plan)
    assert resid.max() < 5e-3


def test_cache_is_used_and_keyed(cfg, clips, monkeypatch):
    import pgmt.motion.builtin as builtin

    def fail(*a, **k):
        raise AssertionError("regenerated although the cache matches")

    monkeypatch.setattr(builtin, "generate_clip", fail)
    again = builtin_clips(cfg)
    np.testing.assert_array_equal(again[0].body_pos_w, clips[0].body_pos_w)
    assert builtin_key(cfg, g1_info()) != builtin_key(MotionConfig(fps=30), g1_info())
    lib = MotionLibrary(load_dataset(MotionConfig(dataset="builtin", cache_dir=cfg.cache_dir)))
    assert lib.num_clips == len(builtin_names()) and set(lib.tags) >= {"locomotion", "dynamic"}
