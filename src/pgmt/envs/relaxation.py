"""Terrain-aware tracking relaxation and global position correction (paper §4.2).

Relaxation: ê = max(0, e − α·χ(family)·τ(level)), with χ = 1 on the families named in the
config (slopes, stairs, boxes), τ(level) = min(τ_max, τ_slope · level) in the objective's unit,
α ≥ 0 per link/joint. Only the lower-body TA terms read it (``state.relax_shift``).

Position correction (decision on frames): the planar error e_xy and the nominal planar reference
velocity v_xy are both expressed in the *heading* frame of the reference anchor (yaw only, z
up); the paper writes the full anchor rotation, which differs only by the pelvis tilt and would
mix vertical motion into the planar command. ṽ_xy = v_xy + clip(g(‖v_xy‖)·λ_pos·e_xy, ±v̄),
g(s) = tanh(s / v₀).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from pgmt import rotations as R
from pgmt.envs.config import PositionCorrectionConfig, RelaxationConfig

OBJECTIVES = ("link_pos", "link_ori", "joint_pos")


def relaxation_tau(level: Tensor, tau_per_level: float, tau_max: float) -> Tensor:
    """τ(level) = min(τ_max, τ_per_level · level); ``level [N]`` (int or float) -> [N] float."""
    return (level.to(torch.float32) * tau_per_level).clamp(max=tau_max)


def relaxation_chi(family: Tensor, relaxed_family_ids: Tensor) -> Tensor:
    """χ(family) ∈ {0, 1}: 1 where ``family [N]`` is in ``relaxed_family_ids [F']`` -> [N] float."""
    return torch.isin(family, relaxed_family_ids).to(torch.float32)


def relax_error(err: Tensor, shift: Tensor) -> Tensor:
    """ê = max(0, e − shift); ``err [N, E]``, ``shift`` broadcastable (e.g. [N, E])."""
    return (err - shift).clamp_min(0.0)


class Relaxation:
    """Per-objective shifts α_j·χ·τ ``[N, E]`` from the terrain family and level of each env."""

    def __init__(
        self,
        cfg: RelaxationConfig,
        family_names: Sequence[str],
        num_elements: dict[str, int],
        device: torch.device | str,
    ) -> None:
        unknown = [f for f in cfg.families if f not in family_names]
        if unknown:
            raise ValueError(f"RelaxationConfig.families {unknown} not in {list(family_names)}")
        self.cfg = cfg
        self.family_ids = torch.tensor(
            [list(family_names).index(f) for f in cfg.families], dtype=torch.long, device=device
        )
        self.alpha: dict[str, Tensor] = {}
        for obj in OBJECTIVES:
            n = num_elements[obj]
            a = torch.as_tensor(cfg.alpha[obj], dtype=torch.float32, device=device)
            if a.ndim == 0:
                a = a.expand(n)
            if a.shape != (n,) or bool((a < 0).any()):
                raise ValueError(
                    f"RelaxationConfig.alpha[{obj!r}] must be a scalar or {n} values >= 0, got {a}"
                )
            self.alpha[obj] = a.clone()

    def shifts(self, family: Tensor, level: Tensor) -> dict[str, Tensor]:
        """name -> ``[N, E]`` relaxation shift in the objective's unit (m or rad)."""
        chi = relaxation_chi(family, self.family_ids)
        out = {}
        for obj in OBJECTIVES:
            tau = relaxation_tau(level, self.cfg.tau_per_level[obj], self.cfg.tau_max[obj])
            out[obj] = (chi * tau).unsqueeze(-1) * self.alpha[obj]
        return out


def speed_gate(speed: Tensor, gate_speed: float) -> Tensor:
    """g(s) = tanh(s / v₀): 0 for a stationary reference, saturating at 1; ``speed`` in m/s."""
    return torch.tanh(speed / gate_speed)


def planar_error_heading(
    ref_anchor_pos_w: Tensor, ref_anchor_quat_w: Tensor, anchor_pos_w: Tensor
) -> Tensor:
    """e_xy = [R_ψ(ref)^T (p_ref − p)]_xy (m): where the reference anchor is, seen from the robot,
    in the reference anchor's heading frame; shapes ``[N, 3]``, ``[N, 4]``, ``[N, 3]`` -> [N, 2]."""
    yaw = R.yaw_from_quat(ref_anchor_quat_w)
    return rotate_xy(ref_anchor_pos_w[..., :2] - anchor_pos_w[..., :2], -yaw)


def rotate_xy(v_xy: Tensor, yaw: Tensor) -> Tensor:
    """Planar vectors ``[..., 2]`` rotated by ``yaw [...]`` (rad) about z."""
    return rotate_xy_cs(v_xy, torch.cos(yaw), torch.sin(yaw))


def rotate_xy_cs(v_xy: Tensor, cos_yaw: Tensor, sin_yaw: Tensor) -> Tensor:
    """`rotate_xy` from the angle's ``cos_yaw``, ``sin_yaw [...]`` (e.g. tabulated once)."""
    c, s = cos_yaw, sin_yaw
    x, y = v_xy[..., 0], v_xy[..., 1]
    return torch.stack((c * x - s * y, s * x + c * y), dim=-1)


def corrected_velocity(v_xy: Tensor, e_xy: Tensor, cfg: PositionCorrectionConfig) -> Tensor:
    """ṽ_xy = v_xy + clip(g(‖v_xy‖)·λ_pos·e_xy, ±v̄) (m/s); ``v_xy [..., 2]``, ``e_xy`` broadcast.

    ``v_xy`` and ``e_xy`` must be in the same frame (the reference heading frame in the env).
    λ_pos = 0 returns ``v_xy`` exactly (pure velocity tracking).
    """
    if cfg.lambda_pos == 0.0:
        return v_xy
    gate = speed_gate(v_xy.norm(dim=-1, keepdim=True), cfg.gate_speed)
    corr = (gate * cfg.lambda_pos * e_xy).clamp(-cfg.max_correction, cfg.max_correction)
    return v_xy + corr
