"""The rules that judge float32 physics against C MuJoCo (tests/physics_parity.py), on
hand-made error profiles whose verdicts are known."""

from __future__ import annotations

import torch

from physics_parity import judge

TOL, CALM = 1e-3, 1e-4


def _traj(profiles: list[list[float]]) -> tuple[torch.Tensor, torch.Tensor]:
    """Trajectories [T, N, 1] whose per-step error against zeros is the given profile."""
    err = torch.tensor(profiles, dtype=torch.float64).T[..., None]  # [T, N, 1]
    return err, torch.zeros_like(err)


def test_jumps_are_flips_and_everything_else_drifts():
    calm = [1e-6, 3e-6, 1e-5, 3e-5, 5e-5, 8e-5]
    profiles = [
        calm,  # agrees throughout: kept
        calm[:4] + [8e-2, 6e-2],  # from calm to 8e-2 in one step: a flip
        calm[:3] + [4e-4, 3e-2, 2e-2],  # via one step between calm and tol: a flip
        [1e-5, 5e-5, 2e-4, 4e-4, 8e-4, 2e-3],  # grows through the band over steps: drift
        [5e-3, 5e-3, 5e-3, 5e-3, 5e-3, 5e-3],  # wrong from the first step (a fault): drift
        [2e-4, 5e-3, 5e-3, 5e-3, 5e-3, 5e-3],  # beyond calm at step 0: drift
    ]
    v = judge(*_traj(profiles), TOL, CALM)
    assert v.flips == [1, 2] and v.drifts == [3, 4, 5]
    assert v.worst_kept == 8e-5
