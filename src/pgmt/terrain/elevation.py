"""Batched elevation maps sampled from the terrain grid on the simulator's device.

Map convention: ``map[n, r, c]`` is the terrain height at the robot-frame offset
``(x_b, y_b) = ((c - h) * res, (r - h) * res)``, ``h = (size - 1) / 2``, where the robot frame is
yaw-aligned (``x_b`` = heading, ``y_b`` = left, z = world up) and centred on the anchor's xy.
So rows follow y_b (right -> left) and columns follow x_b (back -> front), like the world grid
``heights[iy, ix]``; the robot is at the centre cell. With the defaults (21 x 21, 0.1 m) the map
spans 2 m x 2 m. Heights are relative to the anchor (pelvis): ``terrain_z - anchor_z`` (m),
about -0.75 for a G1 standing on flat ground.

Corruption (each part off when its config value is 0), applied in this order to mimic a LiDAR
elevation-mapping pipeline: per-episode offset, per-frame Gaussian noise, missing cells (set to
``missing_value``; ``valid`` is False there), then delivery with a per-episode delay of a few
frames from a ring buffer. Every random draw is a counter-based hash of
``(seed, episode id, frame in episode, cell, stream)``, so the same episode id replays the same
corruption whatever the other envs do, on any device.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from pgmt.hashing import M32 as _M32
from pgmt.hashing import hash32, uniform_open
from pgmt.selection import is_mask, put, take
from pgmt.terrain.config import ElevationConfig
from pgmt.terrain.generator import Terrain

_STREAM_NOISE_A, _STREAM_NOISE_B, _STREAM_DROP, _STREAM_OFFSET, _STREAM_DELAY = range(5)


class HeightGrid:
    """The terrain grid as a device tensor with bilinear lookups and tile lookups."""

    def __init__(self, terrain: Terrain, device: torch.device | str = "cpu") -> None:
        self.device = torch.device(device)
        self.heights = torch.as_tensor(terrain.heights, dtype=torch.float32, device=self.device)
        self.origin_xy_w = torch.as_tensor(
            terrain.origin_xy_w, dtype=torch.float32, device=self.device
        )
        self.resolution_m = float(terrain.resolution_m)
        self.n_border, self.n_tile = terrain.n_border, terrain.n_tile
        self.tile_family = torch.as_tensor(terrain.tile_family, device=self.device)  # [L, C] long
        self.tile_level = torch.as_tensor(terrain.tile_level, device=self.device)  # [L, C] long

    def height_at(self, xy_w: Tensor) -> Tensor:
        """Bilinear height (m, world z) at ``xy_w [..., 2]``; points off the grid take the edge."""
        h, w = self.heights.shape
        f = (xy_w - self.origin_xy_w) / self.resolution_m  # [..., 2] in vertex units
        fx = f[..., 0].clamp(0.0, w - 1)
        fy = f[..., 1].clamp(0.0, h - 1)
        ix = fx.floor().long().clamp(max=w - 2)
        iy = fy.floor().long().clamp(max=h - 2)
        tx, ty = fx - ix, fy - iy
        g = self.heights
        return (
            g[iy, ix] * (1 - tx) * (1 - ty)
            + g[iy, ix + 1] * tx * (1 - ty)
            + g[iy + 1, ix] * (1 - tx) * ty
            + g[iy + 1, ix + 1] * tx * ty
        )

    def tile_at(self, xy_w: Tensor) -> tuple[Tensor, Tensor]:
        """``(level, col)`` long ``[...]`` of the tile under ``xy_w [..., 2]``; -1 off the tiles."""
        f = (xy_w - self.origin_xy_w) / self.resolution_m
        t = torch.floor((f - self.n_border) / self.n_tile).long()
        num_l, num_c = self.tile_family.shape
        col, level = t[..., 0], t[..., 1]
        inside = (col >= 0) & (col < num_c) & (level >= 0) & (level < num_l)
        return torch.where(inside, level, -1), torch.where(inside, col, -1)


class ElevationMap:
    """Yaw-aligned, anchor-relative height maps for ``num_envs`` envs (module docstring)."""

    def __init__(
        self,
        terrain: Terrain,
        cfg: ElevationConfig,
        num_envs: int,
        device: torch.device | str = "cpu",
        seed: int = 0,
    ) -> None:
        if cfg.size < 2:
            raise ValueError(f"size={cfg.size} must be at least 2 cells")
        if cfg.resolution_m <= 0:
            raise ValueError(f"resolution_m={cfg.resolution_m} must be positive")
        if not 0 <= cfg.dropout_prob < 1:
            raise ValueError(f"dropout_prob={cfg.dropout_prob} must lie in [0, 1)")
        if cfg.noise_std_m < 0 or cfg.offset_max_m < 0:
            raise ValueError("noise_std_m and offset_max_m must be non-negative")
        if not 0 <= cfg.delay_min_frames <= cfg.delay_max_frames:
            raise ValueError(
                f"delays ({cfg.delay_min_frames}, {cfg.delay_max_frames}) need "
                "0 <= delay_min_frames <= delay_max_frames"
            )
        if num_envs < 1:
            raise ValueError(f"num_envs={num_envs} must be at least 1")
        self.cfg = cfg
        self.num_envs = num_envs
        self.device = torch.device(device)
        self.grid = HeightGrid(terrain, self.device)
        s = cfg.size
        k = (
            torch.arange(s, device=self.device, dtype=torch.float32) - (s - 1) / 2
        ) * cfg.resolution_m
        gy, gx = torch.meshgrid(k, k, indexing="ij")  # y_b along rows, x_b along columns
        self.grid_xy_b = torch.stack([gx, gy], dim=-1)  # [S, S, 2] robot-frame (x, y) offsets (m)
        self._seed32 = int(hash32(torch.tensor(int(seed) & _M32)).item())
        self._cell_hash = hash32(torch.arange(s * s, device=self.device) + 0x51ED27)  # [S*S]
        n = num_envs
        self._episode_key = torch.zeros(n, dtype=torch.long, device=self.device)  # [N] 32-bit
        self._reset_count = torch.zeros(n, dtype=torch.long, device=self.device)
        self.frame = torch.zeros(n, dtype=torch.long, device=self.device)  # [N] frames this episode
        self.offset_m = torch.zeros(n, device=self.device)  # [N]
        self.delay_frames = torch.zeros(n, dtype=torch.long, device=self.device)  # [N]
        self._depth = cfg.delay_max_frames + 1
        self._buf = torch.zeros(n, self._depth, s, s, device=self.device)  # ring of corrupted maps
        self._buf_valid = torch.ones(n, self._depth, s, s, dtype=torch.bool, device=self.device)
        self._fresh = torch.ones(n, dtype=torch.bool, device=self.device)
        self._ptr = torch.zeros((), dtype=torch.long, device=self.device)  # ring write slot
        self.valid = torch.ones(n, s, s, dtype=torch.bool, device=self.device)  # of the last sample
        self.reset(torch.arange(n, device=self.device))

    def reset(self, env_ids: Tensor, episode_ids: Tensor | None = None) -> None:
        """Start new episodes: draw offset and delay, clear the delay buffer of ``env_ids``.

        ``env_ids``: long ``[M]`` or a bool mask ``[N]`` (`pgmt.selection`). ``episode_ids``
        (long, one per selected row) fixes the random stream of each new episode (evaluation
        passes the matched-episode index); by default ``env_id + num_envs * resets_so_far``.
        """
        sel = env_ids if is_mask(env_ids) else env_ids.to(self.device, torch.long)
        count = take(self._reset_count, sel)
        if episode_ids is None:
            ids = torch.arange(self.num_envs, device=self.device) if is_mask(sel) else sel
            episode_ids = ids + self.num_envs * count
        episode_ids = episode_ids.to(self.device, torch.long)
        put(self._reset_count, sel, count + 1)
        key = hash32(hash32(self._seed32 + (episode_ids & _M32)) ^ ((episode_ids >> 32) & _M32))
        put(self._episode_key, sel, key)
        put(self.frame, sel, 0)
        cfg = self.cfg
        u_off = uniform_open(hash32(key ^ hash32(torch.full_like(key, _STREAM_OFFSET + 0xABC))))
        put(self.offset_m, sel, (2 * u_off - 1) * cfg.offset_max_m)
        u_del = uniform_open(hash32(key ^ hash32(torch.full_like(key, _STREAM_DELAY + 0xDE1))))
        span = cfg.delay_max_frames - cfg.delay_min_frames + 1
        put(
            self.delay_frames, sel, cfg.delay_min_frames + (u_del * span).long().clamp(max=span - 1)
        )
        put(self._fresh, sel, True)

    def points_w(self, anchor_pos_w: Tensor, yaw: Tensor) -> Tensor:
        """World xy ``[N, S, S, 2]`` of the map cells for anchors ``[N, 3]`` and yaws ``[N]``."""
        c, s = torch.cos(yaw)[:, None, None], torch.sin(yaw)[:, None, None]
        x_b, y_b = self.grid_xy_b[..., 0], self.grid_xy_b[..., 1]
        x = anchor_pos_w[:, None, None, 0] + c * x_b - s * y_b
        y = anchor_pos_w[:, None, None, 1] + s * x_b + c * y_b
        return torch.stack([x, y], dim=-1)

    def sample_clean(self, anchor_pos_w: Tensor, yaw: Tensor) -> Tensor:
        """Uncorrupted map ``[N, S, S]`` (m, relative to the anchor z), e.g. for the critic."""
        self._check(anchor_pos_w, yaw)
        h = self.grid.height_at(self.points_w(anchor_pos_w, yaw))
        return h - anchor_pos_w[:, 2, None, None]

    def sample(self, anchor_pos_w: Tensor, yaw: Tensor) -> Tensor:
        """Corrupted, delayed map ``[N, S, S]`` for all envs; advances every env by one frame.

        Missing cells hold ``cfg.missing_value``; ``self.valid [N, S, S]`` tells which cells were
        measured (True) in the returned maps.
        """
        cfg = self.cfg
        n, s = self.num_envs, cfg.size
        clean = self.sample_clean(anchor_pos_w, yaw)  # [N, S, S]
        frame_key = hash32(self._episode_key ^ hash32(self.frame + 0x2545F491))  # [N]

        def celluniform_open(stream: int) -> Tensor:  # [N, S, S]
            h = hash32(frame_key[:, None] ^ hash32(self._cell_hash + stream * 0x9E3779B1)[None])
            return uniform_open(h).view(n, s, s)

        m = clean + self.offset_m[:, None, None]
        if cfg.noise_std_m > 0:
            u1, u2 = celluniform_open(_STREAM_NOISE_A), celluniform_open(_STREAM_NOISE_B)
            m = m + cfg.noise_std_m * torch.sqrt(-2 * torch.log(u1)) * torch.cos(2 * math.pi * u2)
        if cfg.dropout_prob > 0:
            valid = celluniform_open(_STREAM_DROP) >= cfg.dropout_prob
        else:
            valid = torch.ones_like(m, dtype=torch.bool)
        m = torch.where(valid, m, torch.full_like(m, cfg.missing_value))
        # ring buffer: write this frame; fresh episodes see it in every slot (no stale maps)
        slot = self._ptr % self._depth
        fresh = self._fresh[:, None, None, None]
        self._buf.copy_(torch.where(fresh, m[:, None].expand_as(self._buf), self._buf))
        self._buf_valid.copy_(
            torch.where(fresh, valid[:, None].expand_as(self._buf_valid), self._buf_valid)
        )
        self._buf.index_copy_(1, slot.view(1), m.unsqueeze(1))
        self._buf_valid.index_copy_(1, slot.view(1), valid.unsqueeze(1))
        self._fresh.zero_()
        read = (slot - self.delay_frames) % self._depth  # [N]
        ar = torch.arange(n, device=self.device)
        out = self._buf[ar, read]
        self.valid.copy_(self._buf_valid[ar, read])
        self._ptr += 1
        self.frame += 1
        return out

    def _check(self, anchor_pos_w: Tensor, yaw: Tensor) -> None:
        if anchor_pos_w.shape != (self.num_envs, 3) or yaw.shape != (self.num_envs,):
            raise ValueError(
                f"anchor_pos_w {tuple(anchor_pos_w.shape)} / yaw {tuple(yaw.shape)} must be "
                f"[{self.num_envs}, 3] / [{self.num_envs}]"
            )
