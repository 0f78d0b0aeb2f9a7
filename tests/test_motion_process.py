"""Processing: FK against C MuJoCo, resampling keeps timing, velocities vs closed forms,
contacts, the processing cache."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from pgmt.motion import cache as cache_mod
from pgmt.motion.cache import cache_key, load_clip
from pgmt.motion.config import ContactConfig, MotionConfig
from pgmt.motion.formats import write_lafan_csv
from pgmt.motion.process import (
    foot_contacts,
    g1_info,
    model_hash,
    process_clip,
    resample,
    resample_times,
)
from pgmt.motion.testing import synthetic_raw_clip
from pgmt.robot import BODY_NAMES, load_g1_model


def test_body_poses_match_mujoco_fk():
    raw = synthetic_raw_clip(num_frames=20, fps=50.0, joint_amp=0.2)
    clip = process_clip(raw, MotionConfig(fps=50))
    model = load_g1_model()
    data = mujoco.MjData(model)
    for t in (0, 7, 19):
        data.qpos[:] = np.concatenate([raw.root_pos_w[t], raw.root_quat_w[t], raw.joint_pos[t]])
        mujoco.mj_forward(model, data)  # full forward pass, independent of the pipeline's loop
        for b, name in enumerate(BODY_NAMES):
            np.testing.assert_allclose(clip.body_pos_w[t, b], data.body(name).xpos, atol=2e-6)
            q, ref = clip.body_quat_w[t, b], data.body(name).xquat
            assert abs(abs(np.dot(q, ref)) - 1.0) < 1e-6, name
    # root = body 0 = the input root pose
    np.testing.assert_allclose(clip.body_pos_w[:, 0], raw.root_pos_w, atol=1e-6)


def test_resampling_keeps_duration_and_timing():
    T = 91  # 3 s at 30 fps
    x = resample_times(T, 30.0, 50.0)
    assert len(x) == 151 and x[-1] == pytest.approx(T - 1)
    raw = synthetic_raw_clip(num_frames=T, fps=30.0, yaw_rate=1.3, speed=0.7)
    clip = process_clip(raw, MotionConfig(fps=50))
    assert clip.num_frames == 151
    assert clip.duration_s == pytest.approx((T - 1) / 30.0)
    # a length that does not divide: duration kept to within one output period
    for n in (40, 77, 100):
        m = len(resample_times(n, 30.0, 50.0))
        assert 0 <= (n - 1) / 30 - (m - 1) / 50 < 1 / 50
    # linear root motion and constant-rate yaw are reproduced exactly at the new times
    t_out = np.arange(151) / 50.0
    np.testing.assert_allclose(clip.body_pos_w[:, 0, 0], 0.7 * t_out, atol=1e-5)
    yaw = 1.3 * t_out
    ref_q = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], 1)
    np.testing.assert_allclose(np.abs((clip.body_quat_w[:, 0] * ref_q).sum(1)), 1.0, atol=1e-6)


def test_resample_slerp_midpoint():
    q0 = np.array([[1.0, 0, 0, 0], [np.cos(0.5), 0, np.sin(0.5), 0]])  # 0 and 1 rad about y
    pos = np.zeros((2, 3))
    jp = np.array([[0.0] * 29, [1.0] * 29])
    _, q, j = resample(pos, q0, jp, fps_in=1.0, fps_out=2.0)  # frames at t = 0, 0.5, 1
    np.testing.assert_allclose(q[1], [np.cos(0.25), 0, np.sin(0.25), 0], atol=1e-12)
    np.testing.assert_allclose(j[1], 0.5)


def test_velocities_match_closed_forms():
    fps, speed, yaw_rate, amp, f = 50.0, 0.5, 0.8, 0.2, 0.7
    raw = synthetic_raw_clip(
        num_frames=101, fps=fps, yaw_rate=yaw_rate, speed=speed, joint_amp=amp, joint_freq_hz=f
    )
    clip = process_clip(raw, MotionConfig(fps=fps))
    t = np.arange(101) / fps
    inner = slice(1, -1)
    # root (body 0) linear velocity: d/dt (v t, 0, h0 + 0.02 sin(pi t))
    v_ref = np.stack([np.full_like(t, speed), 0 * t, 0.02 * np.pi * np.cos(np.pi * t)], 1)
    np.testing.assert_allclose(clip.body_lin_vel_w[inner, 0], v_ref[inner], atol=2e-4)
    # root angular velocity: constant yaw rate about world z (exact on SO(3))
    np.testing.assert_allclose(clip.body_ang_vel_w[:, 0], [[0, 0, yaw_rate]] * 101, atol=1e-5)
    # joints: q = q0 + a sin(2 pi f t + i)
    w = 2 * np.pi * f
    qd_ref = amp * w * np.cos(w * t[:, None] + np.arange(29)[None])
    np.testing.assert_allclose(clip.joint_vel[inner], qd_ref[inner], atol=amp * w**3 / fps**2)
    # a body frame's angular velocity in world = root yaw rate + its own joints' rates
    # (checked against MuJoCo: mj_forward's cvel of the left hip pitch link, rotational part)
    model = load_g1_model()
    data = mujoco.MjData(model)
    k = 50
    data.qpos[:] = np.concatenate([raw.root_pos_w[k], raw.root_quat_w[k], raw.joint_pos[k]])
    rootv = np.array([speed, 0, 0.02 * np.pi * np.cos(np.pi * t[k])])
    yaw = yaw_rate * t[k]
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    data.qvel[:] = np.concatenate([rootv, R.T @ [0, 0, yaw_rate], qd_ref[k]])
    mujoco.mj_forward(model, data)
    for name in ("left_knee_link", "right_wrist_yaw_link", "torso_link"):
        b = BODY_NAMES.index(name)
        vel = np.zeros(6)
        # mjOBJ_XBODY: velocity of the body frame's origin (mjOBJ_BODY would be at the COM)
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_XBODY, data.body(name).id, vel, 0)
        np.testing.assert_allclose(clip.body_ang_vel_w[k, b], vel[:3], atol=5e-3)
        np.testing.assert_allclose(clip.body_lin_vel_w[k, b], vel[3:], atol=5e-3)  # O(dt²)


def test_contact_rule_on_a_hand_built_trajectory():
    T = 12
    pos = np.zeros((T, 2, 3))
    vel = np.zeros((T, 2, 3))
    quat = np.tile([1.0, 0, 0, 0], (T, 2, 1))
    pos[:, :, 2] = 0.05  # ground estimate = 0.05 (body origins, no sole points given)
    pos[4:8, 0, 2] = 0.15  # left foot lifted in frames 4..7
    vel[3, 0, 0] = 1.0  # left foot moving fast at frame 3 (lift-off)
    pos[6, 1, 2] = 0.09  # right foot: one frame just above the height threshold
    cfg = ContactConfig(height_threshold_m=0.03, speed_threshold_mps=0.35, min_run_frames=2)
    c = foot_contacts(pos, quat, vel, np.zeros((T, 2, 3)), (0, 1), cfg)
    np.testing.assert_array_equal(c[:, 0], [1, 1, 1, 0, 0, 0, 0, 0, 1, 1, 1, 1])
    np.testing.assert_array_equal(c[:, 1], [1] * T)  # one-frame flicker merged


def test_contact_rule_uses_sole_points_and_their_speed():
    # a foot pivoting about its toe: the ankle origin is high and moving, the toe is still
    toe_b = np.array([0.12, 0.0, -0.035])
    T, w = 10, 2.0  # pitch rate (rad/s) about the toe
    phi = 0.05 * np.arange(T)
    quat = np.zeros((T, 2, 4))
    quat[:, :, 0] = np.cos(phi / 2)[:, None]
    quat[:, :, 2] = np.sin(phi / 2)[:, None]
    R = np.array([[[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]] for p in phi])
    pos = np.repeat((-(R @ toe_b))[:, None], 2, 1)  # toe at the world origin
    pos[:, 1, 2] += 0.2  # right foot: same motion 20 cm higher (never touching)
    ang = np.zeros((T, 2, 3))
    ang[:, :, 1] = w
    lin = np.cross(ang, -np.repeat((R @ toe_b)[:, None], 2, 1))  # v_origin = ω × (origin − toe)
    cfg = ContactConfig(height_threshold_m=0.01, speed_threshold_mps=0.05, min_run_frames=1)
    c = foot_contacts(pos, quat, lin, ang, (0, 1), cfg, points_b=np.stack([toe_b, toe_b]))
    assert c[:, 0].all() and not c[:, 1].any()
    assert np.linalg.norm(lin[5, 0]) > 0.1  # the origin itself would fail the speed test
    assert not foot_contacts(pos, quat, lin, ang, (0, 1), cfg)[:, 0].any()


def test_processing_cache_hit_and_model_key(tmp_path, monkeypatch):
    raw = synthetic_raw_clip(num_frames=30, fps=30.0)
    src = tmp_path / "clip.csv"
    write_lafan_csv(src, raw.root_pos_w, raw.root_quat_w, raw.joint_pos)
    cfg = MotionConfig(cache_dir=str(tmp_path / "cache"))
    first = load_clip(src, cfg)
    assert len(list((tmp_path / "cache").glob("clip-*.npz"))) == 1

    def fail(*a, **k):
        raise AssertionError("processed again although the cache entry matches")

    monkeypatch.setattr(cache_mod, "process_clip", fail)
    second = load_clip(src, cfg)
    np.testing.assert_array_equal(second.body_pos_w, first.body_pos_w)
    # a changed model (or source) gives another key, so it is processed again
    info = g1_info()
    model = load_g1_model()
    model.body_pos[3, 0] += 0.01
    assert model_hash(model) != info.model_hash
    other = type(info)(**{**info.__dict__, "model_hash": model_hash(model)})
    assert cache_key("abc", cfg, info) != cache_key("abc", cfg, other)
    assert cache_key("abc", cfg, info) != cache_key("abd", cfg, info)
    with pytest.raises(AssertionError, match="processed again"):
        load_clip(src, cfg, info=other)
    src.write_text(src.read_text().replace("0.76", "0.75", 1))
    with pytest.raises(AssertionError, match="processed again"):
        load_clip(src, cfg)


def test_tag_guess_from_motion():
    from pgmt.motion.process import guess_tag

    info = g1_info()
    fps, T = 50.0, 101
    t = np.arange(T) / fps
    root = np.zeros((T, 3))
    root[:, 2] = 0.75
    joints = np.tile(np.asarray(load_g1_model().qpos0[7:]), (T, 1))
    both = np.ones((T, 2), dtype=bool)
    assert guess_tag(root, joints, both, fps, info) == "standing"
    walk = root.copy()
    walk[:, 0] = 0.8 * t
    assert guess_tag(walk, joints, both, fps, info) == "locomotion"
    low = root.copy()
    low[40:60, 2] = 0.3
    assert guess_tag(low, joints, both, fps, info) == "ground"
    air = both.copy()
    air[40:50] = False  # 0.2 s with both feet off the ground
    assert guess_tag(root, joints, air, fps, info) == "dynamic"
    arms = joints.copy()
    arms[:, 22] += np.sin(2 * np.pi * t)  # right shoulder pitch swings ±1 rad
    assert guess_tag(root, arms, both, fps, info) == "upper_body"
