"""Synthetic clips with known closed-form motion, for tests (here and in other subpackages)."""

from __future__ import annotations

import numpy as np

from pgmt.motion.formats import RawClip


def synthetic_raw_clip(
    num_frames: int = 61,
    fps: float = 50.0,
    name: str = "synthetic",
    yaw_rate: float = 0.8,
    speed: float = 0.5,
    joint_amp: float = 0.2,
    joint_freq_hz: float = 0.7,
) -> RawClip:
    """A standing-height clip: root moving along x at ``speed`` m/s with a small vertical sine,
    turning about z at ``yaw_rate`` rad/s; every joint at its default angle plus
    ``joint_amp · sin(2π f t + i)`` (inside the G1 ranges for ``joint_amp <= 0.2``).

    Closed forms (``t = frame / fps``): root ``x = speed·t``, ``y = 0``,
    ``z = h0 + 0.02 sin(2π·0.5 t)``; root quaternion ``(cos(ψ/2), 0, 0, sin(ψ/2))`` with
    ``ψ = yaw_rate·t``; joint ``i`` = ``q0_i + joint_amp·sin(2π f t + i)``.
    """
    from pgmt.robot import DEFAULT_JOINT_POS, DEFAULT_ROOT_HEIGHT

    t = np.arange(num_frames) / fps
    root = np.stack(
        [speed * t, np.zeros_like(t), DEFAULT_ROOT_HEIGHT + 0.02 * np.sin(2 * np.pi * 0.5 * t)], 1
    )
    yaw = yaw_rate * t
    quat = np.stack([np.cos(yaw / 2), 0 * t, 0 * t, np.sin(yaw / 2)], 1)
    phase = 2 * np.pi * joint_freq_hz * t[:, None] + np.arange(29)[None]
    joints = np.asarray(DEFAULT_JOINT_POS)[None] + joint_amp * np.sin(phase)
    return RawClip(
        name=name,
        source_path=f"<{name}>",
        source_format="synthetic",
        fps=float(fps),
        root_pos_w=root,
        root_quat_w=quat,
        joint_pos=joints,
        source_hash=f"synthetic|{num_frames}|{fps}|{yaw_rate}|{speed}|{joint_amp}|{joint_freq_hz}",
    )
