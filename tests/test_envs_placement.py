"""Placement of a stage-2 episode's reference on its tile, on hand-made ground whose answers
are known: the path centred, a flat start chosen over one astride a riser, the share of the
window on non-flat ground."""

from __future__ import annotations

import pytest
import torch

from pgmt.envs.ground import GroundGrid
from pgmt.envs.placement import PlacementConfig, foot_patch, place

RES = 0.05


def _ground(*steps: tuple[float, float]) -> GroundGrid:
    """A 10 x 10 m grid with its origin at (-5, -5), z = 0 but for steps ``(x, rise)``: the
    ground rises by ``rise`` (m) where x > the step's x."""
    n = int(10 / RES) + 1
    h = torch.zeros(n, n)
    x = -5 + RES * torch.arange(n)
    for at, rise in steps:
        h[:, x > at] += rise
    return GroundGrid(h, torch.tensor([-5.0, -5.0]), RES, "cpu")


def _walk(start_x: float, length: float, samples: int = 21):
    """A straight walk along +x: root path [1, S, 2] and feet [1, S, 2, 2] (0.1 m to each side)."""
    x = start_x + torch.linspace(0, length, samples)
    root = torch.stack((x, torch.zeros(samples)), -1)[None]
    feet = root[:, :, None] + torch.tensor([[0.0, 0.1], [0.0, -0.1]])
    return root, feet


def _place(ground, root, feet, u, **cfg):
    pc = PlacementConfig(**cfg)
    return place(ground, torch.zeros(1, 2), root, feet, u, pc, foot_patch(pc.foot_half_extent_m, "cpu"))


def test_the_path_is_centred_on_the_tile():
    root, feet = _walk(start_x=3.0, length=2.0)  # the clip's own path: x from 3 to 5
    out = _place(_ground(), root, feet, torch.full((1, 2), 0.5), jitter_m=0.0, candidates=1)
    # centred: x from -1 to 1, so the start goes to -1
    torch.testing.assert_close(out.spawn_xy_w, torch.tensor([[-1.0, 0.0]]))
    assert float(out.ground_z) == 0.0 and float(out.nonflat_share) == 0.0


def test_half_the_window_on_a_raised_half_plane():
    root, feet = _walk(start_x=0.0, length=4.0, samples=41)  # placed: x from -2 to 2
    out = _place(_ground((0.0, 0.2)), root, feet, torch.full((1, 2), 0.5),
                 jitter_m=0.0, candidates=1)  # fmt: skip
    # feet at x > 0 (+ the patch's reach) stand on the raised ground: 20 of 41 frames, and the
    # frame at the edge has a patch across it
    assert float(out.nonflat_share) == pytest.approx(21 / 41)


def test_a_flat_candidate_wins_over_one_astride_a_riser():
    root, feet = _walk(start_x=0.0, length=0.0, samples=2)  # standing still at the centre
    ground = _ground((0.03, 0.2))  # a riser 3 cm ahead of the feet's centres
    u = torch.tensor([[0.5, 0.5, 0.0, 0.5]])  # candidate 0: no jitter; 1: 0.5 m back (-x)
    out = _place(ground, root, feet, u, jitter_m=0.5, candidates=2)
    torch.testing.assert_close(out.spawn_xy_w, torch.tensor([[-0.5, 0.0]]))
    assert float(out.ground_z) == 0.0
    # with no flat candidate, the flattest is kept: astride a 5-cm step rather than a 20-cm one
    ground = _ground((0.03, 0.2), (0.53, 0.05))
    u = torch.tensor([[0.5, 0.5, 1.0, 0.5]])  # candidate 1: 0.5 m ahead, astride the small step
    out = _place(ground, root, feet, u, jitter_m=0.5, candidates=2)
    torch.testing.assert_close(out.spawn_xy_w, torch.tensor([[0.5, 0.0]]), atol=1e-6, rtol=0)
    assert 0.2 < float(out.ground_z) < 0.25
