"""Where an episode's reference lies on its terrain tile (stage 2, training and evaluation).

The reference is moved, never turned: its root path over the episode's window (start frame to
start + horizon) is centred on the tile, so a clip that travels crosses the tile's slopes,
risers, boxes and rough ground instead of walking off it; a few jittered candidates are tried
and the first whose ground under both starting feet is flat (within ``flat_tol_m``) is kept,
so a robot never starts astride a riser or a box edge. Every draw is a counter hash of the
episode seed (`pgmt.envs.randomization`), so an evaluation episode is placed the same way for
every policy. The share of the window's frames whose reference feet lie on non-flat ground
(`nonflat`) is what the protocol checks a terrain family against.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from pgmt.envs.ground import GroundGrid


@dataclass(frozen=True)
class PlacementConfig:
    """How stage-2 episodes place their reference on the tile."""

    window_samples: int = 16
    """Frames of the episode's window read for its path's bounds and its feet (evenly spaced)."""
    candidates: int = 16
    """Jittered placements tried per episode for a flat start."""
    jitter_m: float = 0.5
    """Half range of the uniform jitter of each candidate around the centred path (m)."""
    flat_tol_m: float = 0.02
    """A start is flat when the ground under both feet (a patch each) varies by at most this
    (m); where no candidate is, the flattest one is used."""
    foot_half_extent_m: tuple[float, float] = (0.06, 0.03)
    """Half length and half width (m) of the patch under a foot that must be flat at the start
    and that decides whether a foot is on non-flat ground: the middle of the G1's sole (a
    heel or toe may overhang a riser, as on real stairs)."""
    contact_reach_m: float = 0.03
    """A reference foot the clip marks in contact keeps that label only where the terrain under
    its placed sole lies at most this far below it (m): over a pit or stairs going down, the
    flat-ground reference's planted foot touches nothing (labels from the height grid)."""
    nonflat_height_m: float = 0.01
    """Ground counts as non-flat where it lies this far (m) from z = 0, or varies this much
    under a foot patch: slopes, risers and treads, box tops, rough ground."""

    def __post_init__(self) -> None:
        if self.window_samples < 2 or self.candidates < 1:
            raise ValueError(
                f"placement: window_samples={self.window_samples} (>= 2) and "
                f"candidates={self.candidates} (>= 1)"
            )
        if min(self.jitter_m, self.flat_tol_m, self.nonflat_height_m) < 0:
            raise ValueError("placement: jitter_m, flat_tol_m, nonflat_height_m must be >= 0")


def window_points(
    motions, xy_table: Tensor, clip_ids: Tensor, start: Tensor, frames: int, samples: int
) -> Tensor:
    """World xy ``[M, samples, B, 2]`` of the bodies of ``xy_table [F, B, 2]`` (the library's
    frames, e.g. ``motions.body_pos_w[:, bodies, :2]``) at ``samples`` evenly spaced frames of
    ``[start, start + frames]`` of each clip (its last frame where it ends first)."""
    steps = torch.linspace(0.0, float(frames), samples, device=start.device).round().long()
    last = motions.num_frames[clip_ids] - 1  # [M]
    f = torch.minimum(start.long().unsqueeze(-1) + steps, last.unsqueeze(-1))  # [M, S]
    g = motions.offsets[clip_ids].unsqueeze(-1) + f  # [M, S] global frame index
    return xy_table[g.reshape(-1)].reshape(*g.shape, *xy_table.shape[1:])


def nonflat(ground: GroundGrid, xy_w: Tensor, cfg: PlacementConfig, patch: Tensor) -> Tensor:
    """Bool ``[...]``: the ground under a foot patch (``patch [P, 2]``, `foot_patch`) at
    ``xy_w [..., 2]`` is not the flat z = 0 plane (`PlacementConfig.nonflat_height_m`)."""
    h = ground.height_at(xy_w.unsqueeze(-2) + patch)  # [..., P]
    thr = cfg.nonflat_height_m
    return (h.abs().amax(-1) > thr) | (h.amax(-1) - h.amin(-1) > thr)


def foot_patch(half_extent: tuple[float, float], device) -> Tensor:
    """Centre and corners ``[5, 2]`` of an axis-aligned foot patch (m)."""
    a, b = half_extent
    return torch.tensor([[0.0, 0.0], [a, b], [a, -b], [-a, b], [-a, -b]], device=device)


@dataclass
class Placement:
    spawn_xy_w: Tensor  # [M, 2] where the reference's root starts
    ground_z: Tensor  # [M] ground height under the starting feet (m)
    nonflat_share: Tensor  # [M] share of the window's sampled frames with a foot on non-flat ground


def place(
    ground: GroundGrid,
    tile_centre_xy_w: Tensor,
    root_path_xy: Tensor,
    feet_path_xy: Tensor,
    u: Tensor,
    cfg: PlacementConfig,
    patch: Tensor,
) -> Placement:
    """Place each episode's path on its tile.

    ``tile_centre_xy_w [M, 2]``; ``root_path_xy [M, S, 2]`` and ``feet_path_xy [M, S, 2, 2]``
    the clip's own (unplaced) root and foot positions over the window, frame 0 the start;
    ``u [M, 2 K]`` uniforms of the candidates' jitter; ``patch [P, 2]`` the points of a foot
    patch (`foot_patch` of ``cfg.foot_half_extent_m``).
    """
    m, k = root_path_xy.shape[0], cfg.candidates
    lo, hi = root_path_xy.amin(1), root_path_xy.amax(1)  # [M, 2] the path's bounds
    start = root_path_xy[:, 0]
    jitter = (2.0 * u.reshape(m, k, 2) - 1.0) * cfg.jitter_m  # [M, K, 2]
    spawn = tile_centre_xy_w.unsqueeze(1) + (start - (lo + hi) / 2).unsqueeze(1) + jitter
    feet0 = feet_path_xy[:, 0] - start.unsqueeze(1)  # [M, 2 feet, 2] relative to the root
    feet = spawn.unsqueeze(2) + feet0.unsqueeze(1)  # [M, K, 2, 2]
    h = ground.height_at(feet.unsqueeze(-2) + patch)  # [M, K, 2, P]
    spread = h.flatten(-2).amax(-1) - h.flatten(-2).amin(-1)  # [M, K] over both feet
    # the first flat candidate, else the flattest
    score = torch.where(spread <= cfg.flat_tol_m, torch.arange(k, device=u.device) - k, spread)
    pick = score.argmin(1)  # [M]
    rows = torch.arange(m, device=u.device)
    spawn_xy = spawn[rows, pick]  # [M, 2]
    ground_z = h[rows, pick].mean((-1, -2))
    placed_feet = feet_path_xy - start.view(m, 1, 1, 2) + spawn_xy.view(m, 1, 1, 2)  # [M, S, 2, 2]
    on_nonflat = nonflat(ground, placed_feet, cfg, patch).any(-1)  # [M, S]
    return Placement(spawn_xy, ground_z, on_nonflat.float().mean(-1))
