"""Reference states for resets: the G1 standing in its default pose."""

from __future__ import annotations

import torch
from torch import Tensor

from pgmt import robot


def default_state(
    num: int, device: str | torch.device = "cpu", root_height: float | None = None
) -> tuple[Tensor, Tensor]:
    """``qpos [num, 36]``, ``qvel [num, 35]`` (float32): upright at the world origin, default
    joint positions, at rest; pelvis height ``root_height`` (m, default
    `robot.DEFAULT_ROOT_HEIGHT`)."""
    height = robot.DEFAULT_ROOT_HEIGHT if root_height is None else root_height
    qpos = torch.zeros(num, 7 + robot.NUM_JOINTS, device=device)
    qpos[:, 2] = height
    qpos[:, 3] = 1.0  # identity quaternion, wxyz
    qpos[:, 7:] = torch.tensor(list(robot.DEFAULT_JOINT_POS), dtype=torch.float32, device=device)
    qvel = torch.zeros(num, 6 + robot.NUM_JOINTS, device=device)
    return qpos, qvel
