"""Terrain encoders: elevation map -> terrain tokens for the IFM, one interface for all kinds.

``forward(elevation [.., S, S], s_hist [.., D_s], reference [.., K, 61])`` returns
``(tokens [.., n, D], centres_xy_b [.., n, 2])``; centres are each token's robot-frame (x, y)
location in metres (for logging and figures).

Map layout (the one assumption about `pgmt.terrain.ElevationMap.sample`'s output, kept in
`map_cell_xy_b`): ``elevation[.., r, c]`` is the height at robot-frame x = (c - (S-1)/2) * res
(forward), y = (r - (S-1)/2) * res (left): rows follow y, columns follow x, the robot at the
centre cell, like the terrain's world grid (row = y, column = x).

Kinds: ``glimpse`` (learned locations), ``none`` (the glimpse encoder fed a zero map: the
NoHeight ablation), ``fixed`` (predefined locations), ``cnn`` (whole map -> 2x2 token grid).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from pgmt.models._utils import activation as make_activation
from pgmt.models._utils import check_trailing, flat, mlp


def map_cell_xy_b(map_size: int, resolution_m: float) -> Tensor:
    """Robot-frame (x, y) of every map cell, ``[S, S, 2]`` indexed ``[r, c]`` (m)."""
    half = (map_size - 1) / 2
    coords = (torch.arange(map_size, dtype=torch.float32) - half) * resolution_m
    y, x = torch.meshgrid(coords, coords, indexing="ij")  # y varies along rows, x along columns
    return torch.stack((x, y), dim=-1)


def crop_offsets_m(crop_size: int, spacing_m: float) -> Tensor:
    """Sample offsets (dx, dy) of a crop about its centre, ``[crop_size**2, 2]`` (m), row-major
    with rows along y and columns along x (the map's layout)."""
    half = (crop_size - 1) / 2
    o = (torch.arange(crop_size, dtype=torch.float32) - half) * spacing_m
    dy, dx = torch.meshgrid(o, o, indexing="ij")
    return torch.stack((dx.reshape(-1), dy.reshape(-1)), dim=-1)


def bilinear_crops(
    elevation: Tensor, centres_xy_b: Tensor, offsets_m: Tensor, half_extent_m: float
) -> Tensor:
    """Bilinearly sample ``elevation [B, S, S]`` at ``centres_xy_b [B, G, 2] + offsets_m [P, 2]``
    (m, robot frame; points outside the map take the border value) -> ``[B, G, P]``.
    Differentiable in both the map and the centres."""
    pts = centres_xy_b[:, :, None, :] + offsets_m  # [B, G, P, 2] (x, y)
    # grid_sample: grid[..., 0] runs along columns (x), grid[..., 1] along rows (y); with
    # align_corners=True, -1 and +1 are the centres of the first and last cells.
    grid = pts / half_extent_m
    out = F.grid_sample(
        elevation[:, None], grid, mode="bilinear", padding_mode="border", align_corners=True
    )  # [B, 1, G, P]
    return out[:, 0]


class TerrainEncoder(nn.Module):
    """Common shape checks; subclasses implement ``encode`` on a flat batch."""

    num_tokens: int
    token_dim: int

    def __init__(self, token_dim: int, map_size: int, map_resolution_m: float) -> None:
        super().__init__()
        self.token_dim = token_dim
        self.map_size = map_size
        self.map_resolution_m = map_resolution_m
        self.half_extent_m = (map_size - 1) / 2 * map_resolution_m

    def forward(
        self, elevation: Tensor, s_hist: Tensor, reference: Tensor
    ) -> tuple[Tensor, Tensor]:
        """elevation ``[.., S, S]`` (m), s_hist ``[.., D_s]``, reference ``[.., K, 61]`` ->
        tokens ``[.., n, D]``, centres_xy_b ``[.., n, 2]`` (m)."""
        batch = check_trailing("elevation", elevation, (self.map_size, self.map_size))
        for name, x, nd in (("s_hist", s_hist, 1), ("reference", reference, 2)):
            if tuple(x.shape[: x.dim() - nd]) != tuple(batch):
                raise ValueError(
                    f"{name} batch {tuple(x.shape[: x.dim() - nd])} != elevation batch "
                    f"{tuple(batch)}"
                )
        tokens, centres = self.encode(
            flat(elevation, batch, 2), flat(s_hist, batch, 1), flat(reference, batch, 2)
        )
        return (
            tokens.reshape(*batch, self.num_tokens, self.token_dim),
            centres.reshape(*batch, self.num_tokens, 2),
        )

    def encode(self, elevation: Tensor, s_hist: Tensor, reference: Tensor):
        raise NotImplementedError


class CropTokenizer(nn.Module):
    """Bilinear ``crop_size x crop_size`` crops at given centres, then an MLP over
    [crop heights, centre (x, y)] -> one token per crop."""

    def __init__(
        self,
        token_dim: int,
        half_extent_m: float,
        crop_size: int,
        crop_spacing_m: float,
        hidden_dims: Sequence[int],
        act: str,
    ) -> None:
        super().__init__()
        self.half_extent_m = half_extent_m
        self.register_buffer(
            "offsets_m", crop_offsets_m(crop_size, crop_spacing_m), persistent=False
        )
        self.net = mlp(crop_size * crop_size + 2, hidden_dims, token_dim, act)

    def forward(self, elevation: Tensor, centres_xy_b: Tensor) -> Tensor:
        """elevation ``[B, S, S]``, centres ``[B, G, 2]`` -> tokens ``[B, G, D]``."""
        crops = bilinear_crops(elevation, centres_xy_b, self.offsets_m, self.half_extent_m)
        return self.net(torch.cat((crops, centres_xy_b), dim=-1))


def ring_locations_m(num_glimpses: int, radius_m: float = 0.2 * math.sqrt(2.0)) -> Tensor:
    """Initial glimpse centres ``[N_g, 2]``: evenly on a ring about the robot, at angles
    2 pi j / N_g + pi / N_g (N_g >= 2; N_g = 1 looks straight ahead). N_g = 4 gives the `fixed`
    encoder's (+-0.2, +-0.2) m; N_g = 2 gives left/right."""
    j = torch.arange(num_glimpses, dtype=torch.float64)
    phase = math.pi / num_glimpses if num_glimpses > 1 else 0.0
    ang = 2 * math.pi * j / num_glimpses + phase
    return (radius_m * torch.stack((ang.cos(), ang.sin()), dim=-1)).float()


class GlimpseTerrainEncoder(TerrainEncoder):
    """Terrain-glimpse encoder. A position selector MLP over [vec(M), s_hist, vec(C)] predicts
    N_g centres r_j = max_offset * tanh(.) (m, robot frame); bilinear crops there (so the loss
    reaches the selector through the crop values) and the shared token MLP over
    [crop, r_j] give N_g tokens. The selector starts (small last-layer weights, bias at
    `ring_locations_m`) with distinct locations, so the glimpses do not start identical."""

    zero_map = False

    def __init__(
        self,
        token_dim: int,
        num_glimpses: int,
        obs_token_dim: int,
        ref_dim: int,
        num_ref_frames: int,
        map_size: int,
        map_resolution_m: float,
        crop_size: int,
        crop_spacing_m: float,
        max_offset_m: float,
        selector_hidden_dims: Sequence[int],
        token_hidden_dims: Sequence[int],
        activation: str,
    ) -> None:
        super().__init__(token_dim, map_size, map_resolution_m)
        if num_glimpses < 1:
            raise ValueError(f"num_glimpses={num_glimpses}: need at least 1")
        if not 0 < max_offset_m <= self.half_extent_m:
            raise ValueError(
                f"max_offset_m={max_offset_m} must be in (0, {self.half_extent_m}] (map half extent)"
            )
        self.num_tokens = num_glimpses
        self.num_ref_frames = num_ref_frames
        self.ref_dim = ref_dim
        self.max_offset_m = max_offset_m
        in_dim = map_size * map_size + obs_token_dim + num_ref_frames * ref_dim
        self.selector = mlp(in_dim, selector_hidden_dims, 2 * num_glimpses, activation)
        last = self.selector[-1]
        init = ring_locations_m(num_glimpses).clamp(-0.9 * max_offset_m, 0.9 * max_offset_m)
        with torch.no_grad():
            last.weight.mul_(0.01)
            last.bias.copy_(torch.atanh(init / max_offset_m).reshape(-1))
        self.tokenizer = CropTokenizer(
            token_dim, self.half_extent_m, crop_size, crop_spacing_m, token_hidden_dims, activation
        )

    def locations(self, elevation: Tensor, s_hist: Tensor, reference: Tensor) -> Tensor:
        """Glimpse centres ``[B, N_g, 2]`` (m, robot frame), each coordinate in
        [-max_offset_m, max_offset_m]."""
        x = torch.cat((elevation.flatten(1), s_hist, reference.flatten(1)), dim=-1)
        raw = self.selector(x).view(-1, self.num_tokens, 2)
        return self.max_offset_m * torch.tanh(raw)

    def encode(self, elevation: Tensor, s_hist: Tensor, reference: Tensor):
        if self.zero_map:
            elevation = torch.zeros_like(elevation)
        centres = self.locations(elevation, s_hist, reference)
        return self.tokenizer(elevation, centres), centres


class ZeroMapTerrainEncoder(GlimpseTerrainEncoder):
    """The NoHeight ablation (`none`): the glimpse encoder with the elevation map forced to
    zero, so shapes, parameters and the rest of the policy match `glimpse` exactly."""

    zero_map = True


class FixedTerrainEncoder(TerrainEncoder):
    """Crops at predefined robot-frame centres ``locations_m [(x, y)]`` (m) with the glimpse
    encoder's token MLP; no selector."""

    def __init__(
        self,
        token_dim: int,
        locations_m: Sequence[Sequence[float]],
        map_size: int,
        map_resolution_m: float,
        crop_size: int,
        crop_spacing_m: float,
        token_hidden_dims: Sequence[int],
        activation: str,
    ) -> None:
        super().__init__(token_dim, map_size, map_resolution_m)
        loc = torch.tensor([list(p) for p in locations_m], dtype=torch.float32)
        if loc.dim() != 2 or loc.shape[1] != 2 or loc.shape[0] < 1:
            raise ValueError(f"locations_m={locations_m}: give a list of (x, y) pairs in metres")
        if loc.abs().max() > self.half_extent_m:
            raise ValueError(
                f"locations_m={locations_m} leave the map (|x|, |y| <= {self.half_extent_m} m)"
            )
        self.num_tokens = loc.shape[0]
        self.register_buffer("locations_m", loc, persistent=False)
        self.tokenizer = CropTokenizer(
            token_dim, self.half_extent_m, crop_size, crop_spacing_m, token_hidden_dims, activation
        )

    def encode(self, elevation: Tensor, s_hist: Tensor, reference: Tensor):
        centres = self.locations_m.expand(elevation.shape[0], -1, -1)  # [B, G, 2]
        return self.tokenizer(elevation, centres), centres


class CnnTerrainEncoder(TerrainEncoder):
    """The whole map through two stride-2 convolutions (5x5, 3x3), average-pooled to a 2x2
    grid; each cell's features and its approximate centre (+-half/2, +-half/2) go through a
    linear layer -> 4 tokens (row-major: rows y, columns x, like the map)."""

    num_tokens = 4

    def __init__(
        self,
        token_dim: int,
        map_size: int,
        map_resolution_m: float,
        channels: Sequence[int],
        activation: str,
    ) -> None:
        super().__init__(token_dim, map_size, map_resolution_m)
        if len(channels) != 2:
            raise ValueError(f"channels={list(channels)}: give two conv widths, e.g. [16, 32]")
        c1, c2 = channels
        self.conv = nn.Sequential(
            nn.Conv2d(1, c1, kernel_size=5, stride=2, padding=2),
            make_activation(activation),
            nn.Conv2d(c1, c2, kernel_size=3, stride=2, padding=1),
            make_activation(activation),
            nn.AdaptiveAvgPool2d(2),
        )
        q = self.half_extent_m / 2
        centres = torch.tensor([[-q, -q], [q, -q], [-q, q], [q, q]], dtype=torch.float32)
        self.register_buffer("cell_centres_m", centres, persistent=False)  # [4, 2] (x, y)
        self.proj = nn.Linear(c2 + 2, token_dim)

    def encode(self, elevation: Tensor, s_hist: Tensor, reference: Tensor):
        b = elevation.shape[0]
        f = self.conv(elevation[:, None]).flatten(2).transpose(1, 2)  # [B, 4, c2], row-major
        centres = self.cell_centres_m.expand(b, -1, -1)  # [B, 4, 2]
        return self.proj(torch.cat((f, centres), dim=-1)), centres
