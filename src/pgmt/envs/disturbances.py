"""Pushes and kicks during evaluation: `pgmt.pushes.Push` specs as body forces of every env.

Each push acts on its body in the control steps `Push.steps` names (counted in the env's own
episode steps, so every episode gets it at the same time into the episode), as a horizontal
force ``impulse / (steps · dt)`` at the body's centre of mass, ``direction_deg`` from the
robot's heading at the push's first step: what `pgmt.sim2sim.pushes` does to one world.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor

from pgmt import robot
from pgmt import rotations as R
from pgmt.pushes import Push


class Disturbances:
    """The forces ``[N, B, 3]`` a list of pushes puts on ``num_envs`` envs at each step."""

    def __init__(self, pushes: Sequence[Push], control_dt_s: float, num_envs: int,
                 device: torch.device) -> None:  # fmt: skip
        self.pushes = tuple(pushes)
        self.dt = float(control_dt_s)
        self._items = []
        for p in self.pushes:
            steps = p.steps(self.dt)
            force = p.impulse_ns / (len(steps) * self.dt)
            body = robot.BODY_NAMES.index(p.body)
            self._items.append((body, steps.start, steps.stop, force,
                                math.radians(p.direction_deg)))  # fmt: skip
        self._yaw = torch.zeros(num_envs, len(self.pushes), device=device)  # at each push's start
        self._zeros = torch.zeros(num_envs, robot.NUM_BODIES, 3, device=device)

    def forces(self, step: Tensor, root_quat_w: Tensor) -> Tensor:
        """Body forces ``[N, B, 3]`` (N, world) of the step ``step [N]`` (1-based, the step
        being taken) for robots whose root orientation is ``root_quat_w [N, 4]``."""
        out = self._zeros.clone()
        yaw_now = R.yaw_from_quat(root_quat_w.to(out.dtype))
        for k, (body, first, stop, force, direction) in enumerate(self._items):
            self._yaw[:, k] = torch.where(step == first, yaw_now + direction, self._yaw[:, k])
            on = ((step >= first) & (step < stop)).to(out.dtype) * force
            angle = self._yaw[:, k]
            out[:, body, 0] += on * torch.cos(angle)
            out[:, body, 1] += on * torch.sin(angle)
        return out
