"""Recovery curriculum: an offline pool of post-fall states and the schedule of its use.

The pool is made by simulation (``build_recovery_pool``, CLI ``python -m pgmt.envs
recovery-pool --out FILE``): worlds start standing in the default pose with a random heading,
get a strong random push and weakened (or zero) PD gains, and collapse for a few seconds; the
fallen end states (pelvis below ``max_pelvis_height`` above the ground) are kept. On flat
ground (stage 1) the planar position is zeroed, and an episode starting from the pool places
such a state at its spawn point with the episode's heading perturbation. On a terrain
(stage 2) the robots fall on every tile of it and keep where they lay, with their tile: an
episode starting from the pool takes a state of its own tile as it is (a fallen robot moved
onto other ground would intersect it), and its reference starts there.

Schedule: survival of a finished episode = 1 if it ended without a tracking failure, else its
length / horizon; smoothed by an EMA over batches of finished episodes; the probability of a pool start rises linearly from 0 at ``survival_start`` to ``max_fraction`` at
``survival_full`` (RGMT's "more recovery as the policy survives longer").
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from pgmt import robot
from pgmt import rotations as R
from pgmt.envs.config import RecoveryConfig


class RecoveryPool:
    """Post-fall states ``qpos [P, 36]``, ``qvel [P, 35]`` on ``device``: on flat ground with
    planar position 0, or on a terrain with ``tiles [P]`` (the flat tile index level * columns
    + column of each state, absolute positions)."""

    def __init__(self, qpos: Tensor, qvel: Tensor, tiles: Tensor | None = None) -> None:
        if qpos.ndim != 2 or qpos.shape[1] != 36 or qvel.shape != (qpos.shape[0], 35):
            raise ValueError(
                f"recovery pool needs qpos [P, 36] and qvel [P, 35], got {tuple(qpos.shape)} "
                f"and {tuple(qvel.shape)}"
            )
        if qpos.shape[0] == 0:
            raise ValueError("recovery pool is empty; rebuild it with more worlds or rounds")
        self.qpos, self.qvel = qpos.float(), qvel.float()
        self.tiles = None
        if tiles is not None:  # states sorted by tile, with each tile's first row and count
            order = torch.argsort(tiles.long(), stable=True)
            self.qpos, self.qvel, self.tiles = self.qpos[order], self.qvel[order], tiles[order].long()
            num = int(self.tiles.max()) + 1
            self.tile_count = torch.bincount(self.tiles, minlength=num)
            self.tile_first = torch.cumsum(self.tile_count, 0) - self.tile_count

    def __len__(self) -> int:
        return self.qpos.shape[0]

    @classmethod
    def load(cls, path: str | Path, device: torch.device | str = "cpu") -> RecoveryPool:
        with np.load(Path(path)) as f:
            if "qpos" not in f or "qvel" not in f:
                raise ValueError(f"{path}: a recovery pool npz needs the arrays 'qpos' and 'qvel'")
            tiles = torch.as_tensor(f["tiles"], device=device) if "tiles" in f else None
            return cls(torch.as_tensor(f["qpos"], device=device),
                       torch.as_tensor(f["qvel"], device=device), tiles)  # fmt: skip

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {"qpos": self.qpos.cpu().numpy(), "qvel": self.qvel.cpu().numpy()}
        if self.tiles is not None:
            arrays["tiles"] = self.tiles.cpu().numpy()
        np.savez(path, **arrays)
        return path

    def pick_on_tile(self, u: Tensor, tile: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Terrain pools: for uniforms ``u [M]`` a state of each flat tile index ``tile [M]``,
        as it lay -> ``(qpos [M, 36], qvel [M, 35], found [M] bool)`` (False: the tile has
        none; its row holds an arbitrary state)."""
        if self.tiles is None:
            raise ValueError("a flat recovery pool has no tiles: pick() places its states")
        t = tile.long().clamp(0, self.tile_count.numel() - 1)
        count = self.tile_count[t]
        idx = self.tile_first[t] + (u * count).long().clamp_max((count - 1).clamp_min(0))
        idx = idx.clamp(0, len(self) - 1)
        return self.qpos[idx], self.qvel[idx], count > 0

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
    terrain=None,
    decimation: int = robot.CONTROL_DECIMATION,
) -> RecoveryPool:
    """Simulate collapses on the CPU backend and keep the fallen end states.

    Each round: ``num_worlds`` robots in the default pose (random heading) get a planar push of
    ``push_speed`` m/s in a random direction plus a random spin, PD gains scaled by a factor in
    ``gain_scale``, and fall for ``duration_s`` s holding the default targets. With a
    ``terrain`` (a `pgmt.terrain.Terrain`) the robots stand at random points of its tiles, in
    turn, on the ground there, and the pool keeps each state where it lay, with its tile.
    ``decimation``: physics substeps per control step (the env's).
    """
    from pgmt.sim import build_scene, make_sim

    sim = make_sim("mujoco", build_scene(terrain), num_worlds, decimation=decimation,
                   nthread=nthread)  # fmt: skip
    g = torch.Generator().manual_seed(seed)
    ids = torch.arange(num_worlds)
    q0 = torch.as_tensor(robot.DEFAULT_JOINT_POS, dtype=torch.float32)
    keep_q, keep_v, keep_t = [], [], []
    steps = int(round(duration_s / sim.control_dt))
    next_tile = 0
    for _ in range(rounds):
        yaw = torch.rand(num_worlds, generator=g) * 2 * np.pi
        qpos = torch.zeros(num_worlds, 36)
        qpos[:, 2] = robot.DEFAULT_ROOT_HEIGHT
        tile = None
        if terrain is not None:  # tiles in turn, a uniform point of each (inside the margin)
            num_tiles = terrain.num_levels * terrain.num_cols
            tile = (next_tile + torch.arange(num_worlds)) % num_tiles
            next_tile = int(tile[-1]) + 1
            lv, col = (tile // terrain.num_cols).numpy(), (tile % terrain.num_cols).numpy()
            half = terrain.cfg.tile_size_m / 2 - terrain.cfg.tile_margin_m
            xy = np.asarray(terrain.tile_center_w(lv, col)) + (
                torch.rand(num_worlds, 2, generator=g).numpy() * 2 - 1
            ) * half
            qpos[:, :2] = torch.as_tensor(xy, dtype=torch.float32)
            qpos[:, 2] += torch.as_tensor(terrain.height_at(xy), dtype=torch.float32)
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
        ground = 0.0
        if terrain is not None:
            ground = torch.as_tensor(terrain.height_at(qp[:, :2].numpy()), dtype=torch.float32)
        ok = torch.isfinite(qp).all(-1) & torch.isfinite(qv).all(-1)
        ok &= (qp[:, 2] - ground) < max_pelvis_height
        if terrain is None:
            qp[:, :2] = 0.0
        else:  # still on the tile it started on
            lv, col = terrain.tile_at(qp[:, :2].numpy())
            ok &= torch.as_tensor((lv * terrain.num_cols + col) == tile.numpy())
            keep_t.append(tile[ok])
        keep_q.append(qp[ok])
        keep_v.append(qv[ok])
    sim.set_actuator_gains(ids, sim.default_kp.expand(num_worlds, -1).contiguous(),
                           sim.default_kd.expand(num_worlds, -1).contiguous())  # fmt: skip
    tiles = torch.cat(keep_t) if terrain is not None else None
    return RecoveryPool(torch.cat(keep_q), torch.cat(keep_v), tiles)
