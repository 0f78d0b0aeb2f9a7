"""Recovery curriculum: an offline pool of post-fall states and the schedule of its use.

The pool is made by simulation (``build_recovery_pool``, CLI ``python -m pgmt.envs
recovery-pool --out FILE``): worlds start standing in the default pose with a random heading,
get a strong random push and weakened (or zero) PD gains, and collapse for a few seconds; the
fallen end states (pelvis below ``max_pelvis_height``) are kept, planar position zeroed. An
episode starting from the pool places such a state at its spawn point with the episode's
heading perturbation.

Schedule: survival of a finished episode = 1 if it ended without a tracking failure, else its
length / horizon; smoothed by an EMA over batches of finished episodes; the probability of a pool start rises linearly from 0 at ``survival_start`` to ``max_fraction`` at
``survival_full`` (RGMT's "more recovery as the policy survives longer").
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from pgmt import rotations as R
from pgmt.envs.config import RecoveryConfig


class RecoveryPool:
    """Post-fall states ``qpos [P, 36]``, ``qvel [P, 35]`` (planar position 0) on ``device``."""

    def __init__(self, qpos: Tensor, qvel: Tensor) -> None:
        if qpos.ndim != 2 or qpos.shape[1] != 36 or qvel.shape != (qpos.shape[0], 35):
            raise ValueError(
                f"recovery pool needs qpos [P, 36] and qvel [P, 35], got {tuple(qpos.shape)} "
                f"and {tuple(qvel.shape)}"
            )
        if qpos.shape[0] == 0:
            raise ValueError("recovery pool is empty; rebuild it with more worlds or rounds")
        self.qpos, self.qvel = qpos.float(), qvel.float()

    def __len__(self) -> int:
        return self.qpos.shape[0]

    @classmethod
    def load(cls, path: str | Path, device: torch.device | str = "cpu") -> RecoveryPool:
        with np.load(Path(path)) as f:
            if "qpos" not in f or "qvel" not in f:
                raise ValueError(f"{path}: a recovery pool npz needs the arrays 'qpos' and 'qvel'")
            return cls(torch.as_tensor(f["qpos"], device=device),
                       torch.as_tensor(f["qvel"], device=device))  # fmt: skip

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, qpos=self.qpos.cpu().numpy(), qvel=self.qvel.cpu().numpy())
        return path

    def pick(
        self, u: Tensor, spawn_xy: Tensor, ground: Tensor | float, yaw: Tensor
    ) -> tuple[Tensor, Tensor]:
        """States for uniforms ``u [M]`` in [0, 1), placed at ``spawn_xy [M, 2]`` on the ground
        height ``ground`` (m) and turned by ``yaw [M]`` (rad) -> ``(qpos [M, 36], qvel [M, 35])``."""
        idx = (u * len(self)).long().clamp_max(len(self) - 1)
        qpos, qvel = self.qpos[idx].clone(), self.qvel[idx].clone()
        qz = R.quat_from_yaw(yaw)
        qpos[:, :2] = spawn_xy
        qpos[:, 2] = qpos[:, 2] + ground
        qpos[:, 3:7] = R.quat_mul(qz, qpos[:, 3:7])
        qvel[:, :3] = R.quat_apply(qz, qvel[:, :3])  # world-frame linear velocity turns
        return qpos, qvel


class RecoverySchedule:
    """Probability of a pool start from the smoothed survival of finished episodes."""

    def __init__(self, cfg: RecoveryConfig, device: torch.device | str) -> None:
        if not cfg.survival_full > cfg.survival_start:
            raise ValueError(
                f"RecoveryConfig.survival_full={cfg.survival_full} must exceed "
                f"survival_start={cfg.survival_start}"
            )
        self.cfg = cfg
        self.survival = torch.zeros((), device=device)

    @property
    def fraction(self) -> Tensor:
        """Current probability (0-d tensor) that a training episode starts from the pool."""
        c = self.cfg
        ramp = ((self.survival - c.survival_start) / (c.survival_full - c.survival_start)).clamp(
            0, 1
        )
        return c.max_fraction * ramp

    def update(self, survival: Tensor, done: Tensor) -> None:
        """Move the EMA towards the mean ``survival [N]`` of the envs where ``done [N]``."""
        d = done.to(survival.dtype)
        count = d.sum()
        mean = (survival.clamp(0, 1) * d).sum() / count.clamp_min(1.0)
        a = self.cfg.ema
        self.survival.copy_(
            torch.where(count > 0, (1 - a) * self.survival + a * mean, self.survival)
        )

    def state_dict(self) -> dict:
        return {"survival": float(self.survival)}

    def load_state_dict(self, state: dict) -> None:
        self.survival.fill_(float(state["survival"]))


def build_recovery_pool(
    num_worlds: int = 64,
    rounds: int = 4,
    duration_s: float = 3.0,
    seed: int = 0,
    max_pelvis_height: float = 0.45,
    push_speed: tuple[float, float] = (1.0, 3.0),
    gain_scale: tuple[float, float] = (0.0, 0.3),
    nthread: int = 0,
) -> RecoveryPool:
    """Simulate collapses on the CPU backend and keep the fallen end states.

    Each round: ``num_worlds`` robots in the default pose (random heading) get a planar push of
    ``push_speed`` m/s in a random direction plus a random spin, PD gains scaled by a factor in
    ``gain_scale``, and fall for ``duration_s`` s holding the default targets.
    """
    from pgmt import robot
    from pgmt.sim import build_scene, make_sim

    sim = make_sim("mujoco", build_scene(), num_worlds, decimation=4, nthread=nthread)
    g = torch.Generator().manual_seed(seed)
    ids = torch.arange(num_worlds)
    q0 = torch.as_tensor(robot.DEFAULT_JOINT_POS, dtype=torch.float32)
    keep_q, keep_v = [], []
    steps = int(round(duration_s / sim.control_dt))
    for _ in range(rounds):
        yaw = torch.rand(num_worlds, generator=g) * 2 * np.pi
        qpos = torch.zeros(num_worlds, 36)
        qpos[:, 2] = robot.DEFAULT_ROOT_HEIGHT
        qpos[:, 3:7] = R.quat_from_yaw(yaw)
        qpos[:, 7:] = q0
        qvel = torch.zeros(num_worlds, 35)
        ang = torch.rand(num_worlds, generator=g) * 2 * np.pi
        speed = push_speed[0] + (push_speed[1] - push_speed[0]) * torch.rand(
            num_worlds, generator=g
        )
        qvel[:, 0], qvel[:, 1] = speed * torch.cos(ang), speed * torch.sin(ang)
        qvel[:, 3:6] = (torch.rand(num_worlds, 3, generator=g) * 2 - 1) * 2.0
        scale = gain_scale[0] + (gain_scale[1] - gain_scale[0]) * torch.rand(
            num_worlds, 1, generator=g
        )
        sim.set_actuator_gains(ids, sim.default_kp * scale, sim.default_kd * scale.clamp_min(0.05))
        sim.reset(ids, qpos, qvel)
        targets = q0.expand(num_worlds, -1).contiguous()
        for _ in range(steps):
            sim.step(targets)
        qp, qv = sim.qpos.clone(), sim.qvel.clone()
        ok = (
            torch.isfinite(qp).all(-1) & torch.isfinite(qv).all(-1) & (qp[:, 2] < max_pelvis_height)
        )
        qp[:, :2] = 0.0
        keep_q.append(qp[ok])
        keep_v.append(qv[ok])
    sim.set_actuator_gains(ids, sim.default_kp.expand(num_worlds, -1).contiguous(),
                           sim.default_kd.expand(num_worlds, -1).contiguous())  # fmt: skip
    return RecoveryPool(torch.cat(keep_q), torch.cat(keep_v))
