"""Kinematic gait generator: velocity command → footstep plan → swing trajectories → pelvis.

The command (forward/lateral speed in the heading frame, yaw rate) is integrated into a path.
Steps alternate feet at a fixed period: each step is a double-support phase then a swing; a
foot lands where the path will be at the middle of its coming stance (plus half the stance
width sideways), so the pelvis passes over it. Swing feet move with minimum-jerk blends in the
plane and a ``(1 − cos 2πu)/2`` height profile; the pelvis follows the path, sways towards the
support foot and is smoothed. Arms swing against the legs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pgmt.motion.builtin.plan import KinematicPlan, stance_geometry, yaw_quat
from pgmt.motion.builtin.trajectory import gaussian_smooth, min_jerk
from pgmt.motion.process import RobotInfo


@dataclass
class GaitParams:
    """One locomotion clip: command profile and gait shape."""

    vx: float = 0.0
    """Forward speed (m/s, heading frame) at full command."""
    vy: float = 0.0
    """Leftward speed (m/s, heading frame)."""
    yaw_rate: float = 0.0
    """Turn rate (rad/s, counter-clockwise)."""
    yaw_rate_wave_hz: float = 0.0
    """If > 0 the yaw rate follows ``yaw_rate · sin(2π f t)`` (zig-zag)."""
    duration_s: float = 7.0
    """Clip length (s), including standing at both ends."""
    stand_s: float = 0.6
    """Standing still (s) at the start; at the end the robot comes to rest and stands ~0.8 s."""
    ramp_s: float = 1.0
    """Time (s) for the command to reach full speed (and to come back to zero)."""
    step_time_s: float | None = None
    """Time (s) per step; None = from the speed (faster walking, quicker steps)."""
    double_support_s: float = 0.1
    """Both feet on the ground (s) at the start of every step."""
    swing_height_m: float = 0.08
    """Peak ankle lift (m) above its standing height."""
    sway_fraction: float = 0.3
    """Lateral pelvis shift towards the support foot, as a fraction of the half stance width."""


def _step_time(p: GaitParams) -> float:
    if p.step_time_s is not None:
        return p.step_time_s
    speed = np.hypot(p.vx, p.vy)
    return float(np.clip(0.5 - 0.12 * speed, 0.34, 0.5))


def walk_plan(name: str, p: GaitParams, info: RobotInfo, fps: float = 50.0) -> KinematicPlan:
    """A locomotion clip (tag ``locomotion``) following the command profile of ``p``."""
    from pgmt.robot import DEFAULT_JOINT_POS, JOINT_NAMES

    st = stance_geometry(info)
    dt = 1.0 / fps
    T = int(round(p.duration_s * fps)) + 1
    t = np.arange(T) * dt
    step_T = _step_time(p)
    ds = p.double_support_s
    # command envelope: 0 while standing, ramps up, holds, ramps down well before the end
    t_on = p.stand_s
    t_off = p.duration_s - 0.8 - step_T * 2 - p.ramp_s
    env = min_jerk((t - t_on) / p.ramp_s) * (1 - min_jerk((t - t_off) / p.ramp_s))
    wz = p.yaw_rate * env
    if p.yaw_rate_wave_hz > 0:
        wz = wz * np.sin(2 * np.pi * p.yaw_rate_wave_hz * (t - t_on))
    yaw = np.concatenate([[0.0], np.cumsum(wz[:-1]) * dt])
    c, s = np.cos(yaw), np.sin(yaw)
    vxw = c * p.vx * env - s * p.vy * env
    vyw = s * p.vx * env + c * p.vy * env
    path = np.stack([np.concatenate([[0.0], np.cumsum(vxw[:-1]) * dt]),
                     np.concatenate([[0.0], np.cumsum(vyw[:-1]) * dt])], 1)  # fmt: skip

    def path_at(time: float) -> tuple[np.ndarray, float]:
        i = int(np.clip(round(time * fps), 0, T - 1))
        return path[i], yaw[i]

    half_w = 0.5 * (st.foot_xy[0, 1] - st.foot_xy[1, 1])
    foot_x0 = 0.5 * (st.foot_xy[0, 0] + st.foot_xy[1, 0])

    def foot_target(leg: int, time: float) -> tuple[np.ndarray, float]:
        xy, h = path_at(time)
        side = half_w if leg == 0 else -half_w
        off = np.array(
            [foot_x0 * np.cos(h) - side * np.sin(h), foot_x0 * np.sin(h) + side * np.cos(h)]
        )
        return xy + off, h

    # footsteps: (leg, lift time, land time, target xy, target yaw)
    first = 0 if (p.vy >= 0 and p.yaw_rate >= 0) else 1
    steps = []
    t_k = t_on - 0.5 * step_T
    k = 0
    final = [foot_target(0, p.duration_s), foot_target(1, p.duration_s)]
    last = [foot_target(0, 0.0), foot_target(1, 0.0)]
    while t_k + step_T <= p.duration_s - 0.5:
        leg = (first + k) % 2
        land = t_k + step_T
        target = foot_target(leg, land + 0.5 * (step_T + ds))
        done = all(
            np.linalg.norm(last[i][0] - final[i][0]) < 1e-3 and abs(last[i][1] - final[i][1]) < 1e-3
            for i in range(2)
        )
        if t_k > t_off + p.ramp_s and done:
            break
        steps.append((leg, t_k + ds, land, target[0], target[1]))
        last[leg] = target
        t_k += step_T
        k += 1

    foot_xy = np.zeros((T, 2, 2))
    foot_yaw = np.zeros((T, 2))
    foot_z = np.full((T, 2), st.ankle_height)
    stance = np.ones((T, 2), dtype=bool)
    for leg in range(2):
        xy0, h0 = foot_target(leg, 0.0)
        foot_xy[:, leg] = xy0
        foot_yaw[:, leg] = h0
    for leg, t0, t1, xy1, h1 in steps:
        i0 = int(round(t0 * fps))
        i1 = int(round(t1 * fps))
        xy0 = foot_xy[i0, leg].copy()
        h0 = foot_yaw[i0, leg]
        u = (t[i0 : i1 + 1] - t[i0]) / (t[i1] - t[i0])
        sm = min_jerk(u)
        foot_xy[i0 : i1 + 1, leg] = xy0 + (xy1 - xy0) * sm[:, None]
        foot_yaw[i0 : i1 + 1, leg] = h0 + (h1 - h0) * sm
        foot_z[i0 : i1 + 1, leg] += p.swing_height_m * 0.5 * (1 - np.cos(2 * np.pi * u))
        stance[i0 + 1 : i1, leg] = False
        foot_xy[i1:, leg] = xy1
        foot_yaw[i1:, leg] = h1

    # pelvis: the path, swayed towards the support foot, smoothed
    support_left = np.where(~stance[:, 1], 1.0, np.where(~stance[:, 0], 0.0, 0.5))
    support_left = gaussian_smooth(support_left, 0.08 * fps)
    lat = np.stack([-np.sin(yaw), np.cos(yaw)], 1)
    sway = p.sway_fraction * half_w * (2 * support_left - 1)
    pelvis_xy = path + sway[:, None] * lat
    pelvis_xy = gaussian_smooth(pelvis_xy, 0.05 * fps)
    speed = np.hypot(p.vx, p.vy) * env
    pelvis_z = st.pelvis_height - 0.015 - 0.05 * speed
    pelvis_yaw = gaussian_smooth(0.5 * (yaw + foot_yaw.mean(axis=1)), 0.05 * fps)
    pelvis = np.concatenate([pelvis_xy, pelvis_z[:, None]], 1)

    # arms swing against the legs (foot fore-aft offset in the heading frame)
    fwd = np.stack([np.cos(pelvis_yaw), np.sin(pelvis_yaw)], 1)
    diff = ((foot_xy[:, 0] - foot_xy[:, 1]) * fwd).sum(1)  # left ahead of right, m
    joints = np.tile(np.asarray(DEFAULT_JOINT_POS), (T, 1))
    jn = list(JOINT_NAMES)
    joints[:, jn.index("left_shoulder_pitch_joint")] += 0.9 * diff
    joints[:, jn.index("right_shoulder_pitch_joint")] -= 0.9 * diff
    for side in ("left", "right"):
        joints[:, jn.index(f"{side}_elbow_joint")] -= 0.3 * speed
    joints[:, jn.index("waist_yaw_joint")] = -0.3 * diff

    foot_pos = np.concatenate([foot_xy, foot_z[..., None]], 2)
    foot_quat = yaw_quat(foot_yaw)
    return KinematicPlan(
        name=name,
        tag="locomotion",
        fps=fps,
        pelvis_pos_w=pelvis,
        pelvis_quat_w=yaw_quat(pelvis_yaw),
        foot_pos_w=foot_pos,
        foot_quat_w=foot_quat,
        joint_pos=joints,
        stance=stance,
        foot_rot_weight=np.ones((T, 2)),
    )
