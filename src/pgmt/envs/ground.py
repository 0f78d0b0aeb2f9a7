"""Terrain height look-ups on the env's device (bilinear on the shared height grid).

Same convention as ``pgmt.terrain.Terrain.height_at`` (``heights[iy, ix]`` at
``origin_xy_w + (ix, iy) · resolution_m``, clamped at the grid edge), in torch, so rewards and
terminations read terrain-relative heights without leaving the device.
"""

from __future__ import annotations

import torch
from torch import Tensor


class GroundGrid:
    """Bilinear height ``h(x, y)`` (m) of one height grid; ``None`` grid = flat ground at 0."""

    def __init__(
        self, heights, origin_xy_w, resolution_m: float, device: torch.device | str
    ) -> None:
        self.heights = torch.as_tensor(heights, dtype=torch.float32, device=device)  # [H, W]
        if self.heights.ndim != 2 or min(self.heights.shape) < 2:
            raise ValueError(
                f"heights must be [H, W] with H, W >= 2, got {tuple(self.heights.shape)}"
            )
        self.origin = torch.as_tensor(origin_xy_w, dtype=torch.float32, device=device)  # [2]
        self._patch_offsets: dict[tuple[float, float], Tensor] = {}
        self.resolution = float(resolution_m)
        self._flat = self.heights.reshape(-1)
        h, w = self.heights.shape
        # grid-index bounds (x, y) and the flat offsets of a cell's corners 00, 01, 10, 11
        self._max_f = torch.tensor([w - 1.0, h - 1.0], device=device)
        self._max_i = torch.tensor([w - 2.0, h - 2.0], device=device)
        self._zero = torch.zeros(2, device=device)
        self._corners = torch.tensor([0, 1, w, w + 1], device=device)

    @classmethod
    def from_terrain(cls, terrain, device: torch.device | str) -> GroundGrid:
        """From anything with ``heights``, ``origin_xy_w`` and ``resolution_m`` (a ``Terrain``)."""
        return cls(terrain.heights, terrain.origin_xy_w, terrain.resolution_m, device)

    def height_at(self, xy_w: Tensor) -> Tensor:
        """Heights ``[...]`` (m) at world points ``xy_w [..., 2]``.

        Written in few ops (14, each a kernel on CUDA, where the env calls this several times a
        step): one clamp per bound for x and y together, one gather of the four corners, two
        lerps."""
        w = self.heights.shape[1]
        f = ((xy_w - self.origin) / self.resolution).clamp(self._zero, self._max_f)  # grid units
        i = f.floor().clamp(max=self._max_i)  # the cell's lower corner (x, y)
        t = f - i  # position inside the cell (x, y) in [0, 1]
        i00 = (i[..., 1] * w + i[..., 0]).long()
        corners = self._flat[i00.unsqueeze(-1) + self._corners]  # [..., 4]: 00, 01, 10, 11
        rows = torch.lerp(corners[..., 0::2], corners[..., 1::2], t[..., :1])  # along x: [..., 2]
        return torch.lerp(rows[..., 0], rows[..., 1], t[..., 1])  # along y

    def spread_at(self, xy_w: Tensor, yaw: Tensor, half_extent: tuple[float, float]) -> Tensor:
        """max − min height (m) over a yaw-aligned foot patch (centre and 4 corners) ``[...]``.

        ``xy_w [..., 2]`` patch centres, ``yaw [...]`` patch headings (rad), ``half_extent``
        (half length, half width) in m.
        """
        a, b = half_extent
        c, s = torch.cos(yaw), torch.sin(yaw)
        offs = self._patch_offsets.get((a, b))
        if offs is None:  # built once: a host-to-device copy per step would synchronise
            offs = torch.tensor(
                [[0.0, 0.0], [a, b], [a, -b], [-a, b], [-a, -b]], device=xy_w.device
            )  # [5, 2] patch frame
            self._patch_offsets[(a, b)] = offs
        ox = c.unsqueeze(-1) * offs[:, 0] - s.unsqueeze(-1) * offs[:, 1]  # [..., 5]
        oy = s.unsqueeze(-1) * offs[:, 0] + c.unsqueeze(-1) * offs[:, 1]
        pts = xy_w.unsqueeze(-2) + torch.stack((ox, oy), dim=-1)  # [..., 5, 2]
        hts = self.height_at(pts)
        return hts.amax(-1) - hts.amin(-1)
