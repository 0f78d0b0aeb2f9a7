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

    @classmethod
    def from_terrain(cls, terrain, device: torch.device | str) -> GroundGrid:
        """From anything with ``heights``, ``origin_xy_w`` and ``resolution_m`` (a ``Terrain``)."""
        return cls(terrain.heights, terrain.origin_xy_w, terrain.resolution_m, device)

    def height_at(self, xy_w: Tensor) -> Tensor:
        """Heights ``[...]`` (m) at world points ``xy_w [..., 2]``."""
        h, w = self.heights.shape
        f = (xy_w - self.origin) / self.resolution
        fx = f[..., 0].clamp(0.0, w - 1)
        fy = f[..., 1].clamp(0.0, h - 1)
        ix = fx.floor().clamp(max=w - 2)
        iy = fy.floor().clamp(max=h - 2)
        tx, ty = fx - ix, fy - iy
        i00 = (iy * w + ix).long()
        g = self._flat
        h00, h01 = g[i00], g[i00 + 1]
        h10, h11 = g[i00 + w], g[i00 + w + 1]
        return (h00 * (1 - tx) + h01 * tx) * (1 - ty) + (h10 * (1 - tx) + h11 * tx) * ty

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
