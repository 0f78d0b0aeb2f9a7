"""Applying pushes (`pgmt.pushes.Push`) to one C-MuJoCo world of the sim-to-sim loop."""

from __future__ import annotations

import numpy as np

from pgmt import robot


class PushSchedule:
    """Sets ``xfrc_applied`` of a world before each control step's physics."""

    def __init__(self, pushes, world, control_dt_s: float) -> None:
        self.world, self.dt = world, control_dt_s
        self.items = [(p, int(world.body_ids[robot.BODY_NAMES.index(p.body)]),
                       p.steps(control_dt_s)) for p in pushes]  # fmt: skip
        self._yaw: dict[int, float] = {}

    def apply(self, step: int) -> None:
        forces = self.world.data.xfrc_applied
        forces[:] = 0.0
        for k, (push, body, steps) in enumerate(self.items):
            if step not in steps:
                continue
            if k not in self._yaw:  # the robot's heading when the push starts
                w, x, y, z = self.world.data.qpos[3:7]
                self._yaw[k] = float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
            angle = self._yaw[k] + np.radians(push.direction_deg)
            force = push.impulse_ns / (len(steps) * self.dt)
            forces[body, :3] += force * np.array([np.cos(angle), np.sin(angle), 0.0])
