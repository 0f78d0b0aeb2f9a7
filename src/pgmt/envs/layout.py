"""The G1's ``BodyLayout`` (index groups and joint constants) from ``pgmt.robot`` and a scene."""

from __future__ import annotations

import mujoco
import numpy as np
import torch

from pgmt import robot
from pgmt.envs.state import BodyLayout

SOFT_LIMIT_FACTOR = 0.9
"""Soft joint limits span this share of each joint's range, centred (mjlab's default)."""


def _ids(names, pool) -> list[int]:
    return [pool.index(n) for n in names]


def g1_layout(model: mujoco.MjModel, device: torch.device | str) -> BodyLayout:
    """Index groups of ``robot.BODY_NAMES``/``JOINT_NAMES`` and soft joint limits of ``model``.

    Undesired-contact bodies: every link but the ankle and wrist links (feet and hands may
    touch the ground) — the BeyondMimic choice (of those links only the ankle-roll and
    wrist-yaw ones, i.e. feet and hands, have collision geoms). Impact bodies: the pelvis and
    the torso link (the G1's head is part of it).
    """
    bodies, joints = list(robot.BODY_NAMES), list(robot.JOINT_NAMES)
    rng = []
    for name in joints:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise ValueError(f"joint {name!r} missing from the scene")
        rng.append(model.jnt_range[jid])
    lim = torch.as_tensor(np.array(rng), dtype=torch.float32)
    mid, half = lim.mean(-1), 0.5 * (lim[:, 1] - lim[:, 0]) * SOFT_LIMIT_FACTOR
    undesired = [n for n in bodies if not any(k in n for k in ("ankle", "wrist"))]
    L = lambda v: torch.as_tensor(list(v), dtype=torch.long, device=device)  # noqa: E731
    return BodyLayout(
        anchor=bodies.index(robot.ANCHOR_BODY_NAME),
        upper_bodies=L(robot.UPPER_BODY_BODY_IDS),
        lower_bodies=L(robot.LOWER_BODY_BODY_IDS),
        upper_joints=L(robot.UPPER_BODY_JOINT_IDS),
        lower_joints=L(robot.LOWER_BODY_JOINT_IDS),
        feet=L(_ids(robot.FEET_BODY_NAMES, bodies)),
        end_effectors=L(_ids(robot.END_EFFECTOR_BODY_NAMES, bodies)),
        undesired_contact_bodies=L(_ids(undesired, bodies)),
        impact_bodies=L(_ids((robot.ANCHOR_BODY_NAME, robot.TORSO_BODY_NAME), bodies)),
        joint_limits=torch.stack((mid - half, mid + half), -1).to(device),
        default_joint_pos=torch.tensor(robot.DEFAULT_JOINT_POS, dtype=torch.float32, device=device),
    )
