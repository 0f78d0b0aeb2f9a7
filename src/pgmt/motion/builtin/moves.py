"""Non-locomotion clip generators: standing, weight shifts, squats, arm gestures, wrist and waist
circles, punches, jumps, hops, a kick and a kneel-and-rise. Each returns a `KinematicPlan`."""

from __future__ import annotations

import numpy as np

from pgmt.motion.builtin.plan import (
    GRAVITY,
    KinematicPlan,
    euler_quat,
    stance_geometry,
    standing_plan,
    yaw_quat,
)
from pgmt.motion.builtin.trajectory import hermite, keyframe_track, min_jerk
from pgmt.motion.process import RobotInfo


def _j(name: str) -> int:
    from pgmt.robot import JOINT_NAMES

    return JOINT_NAMES.index(name)


def _set_joints(
    plan: KinematicPlan, key_times, keys: dict[str, list[float]], relative: bool = True
) -> None:
    """Drive named joints through keyframes (offsets from the plan's values if ``relative``)."""
    t = np.arange(plan.num_frames) / plan.fps
    for name, values in keys.items():
        track = keyframe_track(t, key_times, np.asarray(values))[:, 0]
        i = _j(name)
        plan.joint_pos[:, i] = plan.joint_pos[:, i] + track if relative else track


def _set_pelvis(
    plan: KinematicPlan, key_times, dx=None, dy=None, dz=None, roll=None, pitch=None, yaw=None
) -> None:
    """Move the pelvis through keyframes of offsets (m, rad) from the standing pose."""
    t = np.arange(plan.num_frames) / plan.fps
    n = len(key_times)

    def k(v):
        values = np.zeros(n) if v is None else np.asarray(v, float)
        return keyframe_track(t, key_times, values)[:, 0]

    plan.pelvis_pos_w[:, 0] += k(dx)
    plan.pelvis_pos_w[:, 1] += k(dy)
    plan.pelvis_pos_w[:, 2] += k(dz)
    plan.pelvis_quat_w = euler_quat(k(roll), k(pitch), k(yaw))


def stand_idle(info: RobotInfo) -> KinematicPlan:
    """Quiet standing with slow breathing-like pelvis motion (tag ``standing``)."""
    plan = standing_plan("stand_idle", "standing", 5.0, info)
    _set_pelvis(plan, [0, 1.5, 3, 4.5, 5], dz=[0, -0.01, 0, -0.01, 0], pitch=[0, 0.02, 0, 0.02, 0])
    return plan


def weight_shift_lateral(info: RobotInfo) -> KinematicPlan:
    """Pelvis sways left and right over the feet (tag ``standing``)."""
    plan = standing_plan("weight_shift_lateral", "standing", 6.0, info)
    _set_pelvis(plan, [0, 0.7, 1.9, 3.1, 4.3, 5.5, 6.0], dy=[0, 0.07, -0.07, 0.07, -0.07, 0, 0],
                dz=[0, -0.02, -0.02, -0.02, -0.02, 0, 0], roll=[0, -0.05, 0.05, -0.05, 0.05, 0, 0])  # fmt: skip
    return plan


def weight_shift_fore_aft(info: RobotInfo) -> KinematicPlan:
    """Pelvis leans forward and back over the feet, arms balancing (tag ``standing``)."""
    plan = standing_plan("weight_shift_fore_aft", "standing", 6.0, info)
    key = [0, 1.0, 2.2, 3.4, 4.6, 5.5, 6.0]
    _set_pelvis(plan, key, dx=[0, 0.04, -0.04, 0.04, -0.04, 0, 0], pitch=[0, 0.15, -0.05, 0.15, -0.05, 0, 0],
                dz=[0, -0.03, -0.02, -0.03, -0.02, 0, 0])  # fmt: skip
    arms = [0, -0.4, 0.2, -0.4, 0.2, 0, 0]
    _set_joints(plan, key, {"left_shoulder_pitch_joint": arms, "right_shoulder_pitch_joint": arms})
    return plan


def squats(info: RobotInfo, depth_m: float = 0.22, name: str = "squats") -> KinematicPlan:
    """Two squats: pelvis down by ``depth_m``, hips back, torso leaning, arms forward (tag
    ``standing``)."""
    plan = standing_plan(name, "standing", 7.0, info)
    key = [0, 0.8, 2.0, 2.6, 3.8, 4.6, 5.8, 7.0]
    down = [0, 0, 1, 1, 0, 1, 0, 0]
    d = np.asarray(down, float)
    _set_pelvis(plan, key, dx=-0.06 * d, dz=-depth_m * d, pitch=0.35 * d)
    _set_joints(plan, key, {
        "left_shoulder_pitch_joint": -1.1 * d, "right_shoulder_pitch_joint": -1.1 * d,
        "left_elbow_joint": 0.6 * d, "right_elbow_joint": 0.6 * d, "waist_pitch_joint": 0.1 * d,
    })  # fmt: skip
    return plan


def arm_wave(info: RobotInfo) -> KinematicPlan:
    """Right arm raised to the side, forearm waving (tag ``upper_body``)."""
    plan = standing_plan("arm_wave", "upper_body", 6.0, info)
    key = [0, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0]
    up = np.array([0, 1, 1, 1, 1, 1, 1, 1, 0, 0], float)
    wave = np.array([0, 0, 0.5, -0.3, 0.5, -0.3, 0.5, 0, 0, 0])
    _set_joints(plan, key, {
        "right_shoulder_roll_joint": -1.2 * up, "right_shoulder_yaw_joint": 1.2 * up,
        "right_elbow_joint": -1.0 * up + wave, "waist_roll_joint": 0.05 * up,
        "right_wrist_roll_joint": 0.8 * wave, "right_wrist_yaw_joint": 0.4 * wave,
    })  # fmt: skip
    return plan


def arms_raise(info: RobotInfo) -> KinematicPlan:
    """Both arms raised forward-up twice, then out to the sides (tag ``upper_body``)."""
    plan = standing_plan("arms_raise", "upper_body", 7.0, info)
    key = [0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    fwd = np.array([0, 1, 0, 1, 0, 0, 0, 0], float)
    side = np.array([0, 0, 0, 0, 0, 1, 0, 0], float)
    _set_joints(plan, key, {
        "left_shoulder_pitch_joint": -2.4 * fwd, "right_shoulder_pitch_joint": -2.4 * fwd,
        "left_elbow_joint": 0.8 * fwd + 0.9 * side, "right_elbow_joint": 0.8 * fwd + 0.9 * side,
        "left_shoulder_roll_joint": 1.2 * side + 0.35 * fwd,
        "right_shoulder_roll_joint": -1.2 * side - 0.35 * fwd,
        "left_shoulder_yaw_joint": 0.5 * side, "right_shoulder_yaw_joint": -0.5 * side,
    })  # fmt: skip
    _set_pelvis(plan, key, pitch=-0.04 * fwd)
    return plan


def punches(info: RobotInfo) -> KinematicPlan:
    """Boxing guard, alternating jabs with torso twist (tag ``upper_body``)."""
    plan = standing_plan("punches", "upper_body", 7.0, info)
    key = [0, 0.8, 1.3, 1.7, 2.2, 2.6, 3.1, 3.5, 4.0, 4.4, 4.9, 5.3, 6.2, 7.0]
    guard = np.array([0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0], float)
    left = np.array([0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0], float)
    right = np.array([0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0, 0], float)

    def arm(g, p):  # shoulder pitch, elbow: guard = fist near the chin, punch = arm straight ahead
        return -0.9 * g - 0.6 * p, -0.7 * g + 1.6 * p

    lsp, lel = arm(guard, left)
    rsp, rel = arm(guard, right)
    _set_joints(plan, key, {
        "left_shoulder_pitch_joint": lsp, "left_elbow_joint": lel,
        "right_shoulder_pitch_joint": rsp, "right_elbow_joint": rel,
        "left_shoulder_roll_joint": -0.1 * guard, "right_shoulder_roll_joint": 0.1 * guard,
        "waist_yaw_joint": -0.35 * left + 0.35 * right,
        "left_wrist_roll_joint": 0.6 * left, "right_wrist_roll_joint": -0.6 * right,
    })  # fmt: skip
    _set_pelvis(plan, key, dz=-0.03 * guard, yaw=-0.1 * left + 0.1 * right)
    return plan


def torso_twist(info: RobotInfo) -> KinematicPlan:
    """Waist yaw left and right with arms out (tag ``upper_body``)."""
    plan = standing_plan("torso_twist", "upper_body", 6.0, info)
    key = [0, 0.8, 1.8, 2.8, 3.8, 4.8, 6.0]
    out = np.array([0, 1, 1, 1, 1, 0, 0], float)
    tw = np.array([0, 0, 1, -1, 1, 0, 0], float)
    _set_joints(plan, key, {
        "waist_yaw_joint": 0.9 * tw, "left_shoulder_roll_joint": 1.0 * out,
        "right_shoulder_roll_joint": -1.0 * out, "left_elbow_joint": 0.6 * out,
        "right_elbow_joint": 0.6 * out,
    })  # fmt: skip
    return plan


def wrists_and_waist(info: RobotInfo) -> KinematicPlan:
    """Arms half raised, wrists circling (roll, pitch, yaw), shoulders turning in and out, the
    waist rolling and bending (tag ``upper_body``): the joints the other clips barely move, so
    the observation normaliser sees them vary."""
    plan = standing_plan("wrists_and_waist", "upper_body", 8.0, info)
    key = [0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
    up = np.array([0, 1, 1, 1, 1, 1, 1, 0, 0], float)
    a = np.array([0, 0, 1, -1, 1, -1, 0, 0, 0], float)  # one phase of the circles
    b = np.array([0, 1, -1, 1, -1, 1, -1, 0, 0], float)  # the other
    _set_joints(plan, key, {
        "left_shoulder_pitch_joint": -0.8 * up, "right_shoulder_pitch_joint": -0.8 * up,
        "left_elbow_joint": 0.5 * up, "right_elbow_joint": 0.5 * up,
        "left_shoulder_yaw_joint": 0.6 * a, "right_shoulder_yaw_joint": -0.6 * a,
        "left_wrist_roll_joint": 0.9 * a, "right_wrist_roll_joint": -0.9 * b,
        "left_wrist_pitch_joint": 0.7 * b, "right_wrist_pitch_joint": 0.7 * a,
        "left_wrist_yaw_joint": 0.6 * a, "right_wrist_yaw_joint": -0.6 * b,
        "waist_roll_joint": 0.2 * b, "waist_pitch_joint": 0.2 * a,
    })  # fmt: skip
    return plan


def _flight_plan(
    name: str,
    info: RobotInfo,
    jumps: list[tuple[float, float, float, float]],
    duration_s: float,
    crouch_m: float = 0.15,
) -> KinematicPlan:
    """Jumps ``(t_start, apex_height_m, forward_m, turn_rad)``: crouch, push, ballistic flight
    with the legs held, landing absorbed into a crouch, stand up. Tag ``dynamic``."""
    st = stance_geometry(info)
    plan = standing_plan(name, "dynamic", duration_s, info)
    fps = plan.fps
    T = plan.num_frames
    t = np.arange(T) / fps
    z_stand = st.pelvis_height
    z_low = z_stand - crouch_m
    z_to = st.straight_leg_pelvis_height - 0.02  # take-off/touch-down: legs almost straight
    z = np.full(T, z_stand)
    x = np.zeros(T)
    yaw = np.zeros(T)
    flying = np.zeros(T, dtype=bool)
    feet_x = np.zeros(T)  # feet translation (fore-aft) and rotation (yaw) about the start pose
    feet_yaw = np.zeros(T)
    x0 = 0.0
    yaw0 = 0.0
    for t0, apex, fwd, turn in jumps:
        v0 = np.sqrt(2 * GRAVITY * apex)
        t_fl = 2 * v0 / GRAVITY
        t_c = t0 + 0.45  # crouch reached
        t_up = t_c + 2 * (z_to - z_low) / v0  # push: average speed v0/2
        t_dn = t_up + t_fl
        t_ab = t_dn + 0.3  # absorbed
        t_end = t_ab + 0.5  # standing again
        vx = fwd / t_fl
        wz = turn / t_fl
        seg = lambda a, b: (t >= a) & (t < b)  # noqa: E731
        m = seg(t0, t_c)
        z[m] = hermite(t[m], t0, t_c, z_stand, 0, z_low, 0)
        m = seg(t_c, t_up)
        z[m] = hermite(t[m], t_c, t_up, z_low, 0, z_to, v0)
        x[m] = x0 + hermite(t[m], t_c, t_up, 0, 0, 0.0, vx)
        yaw[m] = yaw0
        m = seg(t_up, t_dn)
        tau = t[m] - t_up
        z[m] = z_to + v0 * tau - 0.5 * GRAVITY * tau**2
        x[m] = x0 + vx * tau
        yaw[m] = yaw0 + wz * tau
        flying[m] = True
        m = seg(t_dn, t_ab)
        z[m] = hermite(t[m], t_dn, t_ab, z_to, -v0, z_low, 0)
        x[m] = x0 + fwd + hermite(t[m], t_dn, t_ab, 0.0, vx, 0.0, 0)
        m = seg(t_ab, t_end)
        z[m] = hermite(t[m], t_ab, t_end, z_low, 0, z_stand, 0)
        m = t >= t_dn
        x[m & (t >= t_ab)] = x0 + fwd
        yaw[m] = yaw0 + turn
        feet_x[m] = x0 + fwd
        feet_yaw[m] = yaw0 + turn
        x0 += fwd
        yaw0 += turn
    # hold everything after the last jump; push phase uses the current feet pose
    plan.pelvis_pos_w[:, 2] = z
    c, s = np.cos(feet_yaw), np.sin(feet_yaw)
    base = np.tile(st.foot_xy, (T, 1, 1))  # [T, 2, 2]
    feet = np.stack([c[:, None] * base[..., 0] - s[:, None] * base[..., 1],
                     s[:, None] * base[..., 0] + c[:, None] * base[..., 1]], -1)  # fmt: skip
    feet[..., 0] += feet_x[:, None]
    # in flight the feet move rigidly with the pelvis (legs held at the take-off pose)
    fl_idx = np.flatnonzero(flying)
    if fl_idx.size:
        for run in np.split(fl_idx, np.flatnonzero(np.diff(fl_idx) > 1) + 1):
            i_to = run[0] - 1
            for i in run:
                dyaw = yaw[i] - yaw[i_to]
                cc, ss = np.cos(dyaw), np.sin(dyaw)
                rel = feet[i_to] - [x[i_to], 0.0]
                feet[i] = np.stack(
                    [cc * rel[:, 0] - ss * rel[:, 1], ss * rel[:, 0] + cc * rel[:, 1]], -1
                ) + [x[i], 0.0]
            plan.foot_pos_w[run, :, 2] = st.ankle_height + np.maximum(z[run] - z_to, 0.0)[:, None]
    plan.pelvis_pos_w[:, 0] = x
    plan.pelvis_pos_w[:, 1] = 0.0
    plan.foot_pos_w[:, :, :2] = feet
    pitch = 0.25 * np.clip((z_stand - z) / crouch_m, 0, 1)  # lean forward when crouched
    plan.pelvis_quat_w = euler_quat(np.zeros(T), pitch, yaw)
    foot_yaw = np.where(flying, yaw, feet_yaw)
    plan.foot_quat_w = np.stack([yaw_quat(foot_yaw), yaw_quat(foot_yaw)], 1)
    plan.stance = np.stack([~flying, ~flying], 1)
    # arms swing back in the crouch and up through the jump
    crouch = np.clip((z_stand - z) / crouch_m, 0, 1)
    air = np.clip((z - z_to) / 0.1, 0, 1)
    for side in ("left", "right"):
        plan.joint_pos[:, _j(f"{side}_shoulder_pitch_joint")] += 0.6 * crouch - 1.0 * air
    return plan


def jump_vertical(info: RobotInfo) -> KinematicPlan:
    return _flight_plan("jump_vertical", info, [(0.8, 0.12, 0.0, 0.0), (3.0, 0.12, 0.0, 0.0)], 5.0)


def jump_forward(info: RobotInfo) -> KinematicPlan:
    return _flight_plan("jump_forward", info, [(0.8, 0.12, 0.3, 0.0), (3.0, 0.12, 0.3, 0.0)], 5.0)


def jump_turn(info: RobotInfo) -> KinematicPlan:
    return _flight_plan(
        "jump_turn", info, [(0.8, 0.15, 0.0, np.pi / 2), (3.0, 0.15, 0.0, -np.pi / 2)], 5.0
    )


def hops(info: RobotInfo) -> KinematicPlan:
    jumps = [(0.8 + 1.6 * i, 0.06, 0.0, 0.0) for i in range(3)]
    return _flight_plan("hops", info, jumps, 6.0, crouch_m=0.1)


def front_kick(info: RobotInfo) -> KinematicPlan:
    """Weight onto the left foot, right front kick, back to standing (tag ``dynamic``)."""
    plan = standing_plan("front_kick", "dynamic", 6.0, info)
    t = np.arange(plan.num_frames) / plan.fps
    key = [0, 1.0, 1.6, 2.0, 2.4, 2.9, 3.3, 3.8, 4.2, 4.6, 5.2, 6.0]
    shift = np.array([0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0], float)
    lift = np.array([0, 0, 1, 2, 1, 0, 0, 1, 2, 1, 0, 0], float)  # 1 = knee up, 2 = kick out
    _set_pelvis(plan, key, dy=0.09 * shift, dz=-0.02 * shift, pitch=-0.05 * (lift > 0))
    kx = np.where(lift == 2, 0.5, np.where(lift == 1, 0.12, 0.0))
    kz = np.where(lift == 2, 0.36, np.where(lift == 1, 0.22, 0.0))
    dx = keyframe_track(t, key, kx)[:, 0]
    dz = keyframe_track(t, key, kz)[:, 0]
    plan.foot_pos_w[:, 1, 0] += dx
    plan.foot_pos_w[:, 1, 2] += dz
    plan.stance[:, 1] = dz < 1e-3
    plan.foot_rot_weight[:, 1] = np.where(plan.stance[:, 1], 1.0, 0.05)
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        plan.joint_pos[:, _j(f"{side}_shoulder_roll_joint")] += (
            sgn * 0.4 * keyframe_track(t, key, shift)[:, 0]
        )
    return plan


TOE_POINT_B = np.array([0.12, 0.0, -0.035])
"""Toe contact point in the ankle-roll-link frame (front foot capsule, bottom), m."""


def _pitch_quat(phi: np.ndarray) -> np.ndarray:
    z = np.zeros_like(phi)
    return euler_quat(z, phi, z)


def kneel_and_rise(info: RobotInfo, knee_height_m: float = 0.045) -> KinematicPlan:
    """Reverse lunge onto the right knee, kneel, rise and step back in (tag ``ground``).

    The right foot steps back flat, then pivots about its toes (heel up) while the pelvis sinks
    until the right knee touches the ground; the pelvis height of the kneel is found by IK so
    that the knee joint sits ``knee_height_m`` above the ground (shin capsule on the floor).
    """
    from pgmt.motion.builtin.ik import LegIK

    st = stance_geometry(info)
    plan = standing_plan("kneel_and_rise", "ground", 8.0, info)
    T, fps = plan.num_frames, plan.fps
    t = np.arange(T) / fps
    z0 = st.pelvis_height
    back = -0.51  # rear ankle x when the right foot lands flat behind
    phi_max = np.radians(60.0)
    # rear (right) foot: swing back onto the toes (heel slightly up), pivot about the toes while
    # sinking, pivot back, swing forward to the standing pose
    phi1 = np.radians(20.0)
    phi = keyframe_track(
        t,
        [0, 0.8, 1.6, 2.0, 3.2, 4.6, 5.8, 6.6, 8.0],
        [0, 0, phi1, phi1, phi_max, phi_max, phi1, 0, 0],
    )[:, 0]
    toe_w = np.array([back + TOE_POINT_B[0], st.foot_xy[1, 1], st.ankle_height + TOE_POINT_B[2]])

    def toe_ankle(ph: np.ndarray) -> np.ndarray:  # ankle position keeping the toe point at toe_w
        c, s = np.cos(ph), np.sin(ph)
        rc = np.stack(
            [
                TOE_POINT_B[0] * c + TOE_POINT_B[2] * s,
                0 * c,
                -TOE_POINT_B[0] * s + TOE_POINT_B[2] * c,
            ],
            -1,
        )
        return toe_w - rc

    flat = np.array([st.foot_xy[1, 0], st.foot_xy[1, 1], st.ankle_height])
    land = toe_ankle(np.array(phi1))
    ankle = np.tile(flat, (T, 1))
    on_toes = (t >= 1.6) & (t <= 5.8)
    ankle[on_toes] = toe_ankle(phi[on_toes])
    for a, b, p0, p1 in ((0.8, 1.6, flat, land), (5.8, 6.6, land, flat)):
        m = (t > a) & (t < b)
        u = (t[m] - a) / (b - a)
        ankle[m] = p0 + (p1 - p0) * min_jerk(u)[:, None]
        ankle[m, 2] += 0.06 * 0.5 * (1 - np.cos(2 * np.pi * u))
    swing = ((t > 0.8) & (t < 1.6)) | ((t > 5.8) & (t < 6.6))
    plan.foot_pos_w[:, 1] = ankle
    plan.foot_quat_w[:, 1] = _pitch_quat(phi)
    plan.stance[:, 1] = ~swing & ~on_toes
    plan.foot_rot_weight[swing, 1] = 0.02  # orientation matters little in the air
    # arms: slightly forward, hands towards the front knee while kneeling
    kneel = keyframe_track(t, [0, 2.0, 3.2, 4.6, 5.8, 8.0], [0, 0, 1, 1, 0, 0])[:, 0]
    for side in ("left", "right"):
        plan.joint_pos[:, _j(f"{side}_shoulder_pitch_joint")] -= 0.5 * kneel
        plan.joint_pos[:, _j(f"{side}_elbow_joint")] += 0.2 * kneel

    def with_pelvis(z_kneel: float) -> KinematicPlan:
        p = KinematicPlan(**{**plan.__dict__})
        key = [0, 0.8, 1.6, 2.0, 3.2, 4.6, 5.8, 6.6, 7.4, 8.0]
        zs = [z0, z0, 0.6, 0.6, z_kneel, z_kneel, 0.6, 0.6, z0, z0]
        xs = [0, 0, -0.06, -0.06, -0.11, -0.11, -0.06, -0.06, 0, 0]
        ys = [0, 0.03, 0.02, 0, 0, 0, 0, 0.02, 0, 0]
        pitch = [0, 0, 0.05, 0.05, 0.15, 0.15, 0.05, 0.05, 0, 0]
        p.pelvis_pos_w = plan.pelvis_pos_w.copy()
        p.pelvis_pos_w[:, 0] = keyframe_track(t, key, xs)[:, 0]
        p.pelvis_pos_w[:, 1] = keyframe_track(t, key, ys)[:, 0]
        p.pelvis_pos_w[:, 2] = keyframe_track(t, key, zs)[:, 0]
        zero = np.zeros(T)
        p.pelvis_quat_w = euler_quat(zero, keyframe_track(t, key, pitch)[:, 0], zero)
        return p

    # find the kneel height: bisection on the right knee height at the middle of the kneel
    ik = LegIK(info)
    knee = info.body_names.index("right_knee_link")
    mid = int(round(3.9 * fps))
    lo, hi = 0.3, 0.6
    for _ in range(14):
        z = 0.5 * (lo + hi)
        p = with_pelvis(z)
        one = KinematicPlan(
            **{
                k: (v[mid : mid + 1] if isinstance(v, np.ndarray) else v)
                for k, v in p.__dict__.items()
            }
        )
        q, _ = ik.solve(one)
        from pgmt.motion.process import forward_kinematics

        pos, _ = forward_kinematics(info, one.pelvis_pos_w, one.pelvis_quat_w, q)
        if pos[0, knee, 2] > knee_height_m:
            hi = z
        else:
            lo = z
    return with_pelvis(0.5 * (lo + hi))


ALL_MOVES = (
    stand_idle, weight_shift_lateral, weight_shift_fore_aft, squats, arm_wave, arms_raise,
    punches, torso_twist, wrists_and_waist, jump_vertical, jump_forward, jump_turn, hops, front_kick, kneel_and_rise,
)  # fmt: skip
