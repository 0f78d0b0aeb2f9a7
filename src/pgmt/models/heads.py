"""Actor and critic heads on top of the shared intent token s_int."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

from pgmt.models._utils import check_trailing, mlp


class ActorHead(nn.Module):
    """MLP([o_t, s_int]) -> action mean ``[.., A]``; std = exp(log_std), one state-independent
    parameter per action dim, returned expanded to the mean's shape. The last layer starts
    small (x0.01) so the first actions sit near the default pose."""

    def __init__(
        self,
        obs_dim: int,
        token_dim: int,
        action_dim: int,
        hidden_dims: Sequence[int],
        activation: str,
        init_std: float,
    ) -> None:
        super().__init__()
        if init_std <= 0:
            raise ValueError(f"init_std={init_std} must be > 0")
        self.obs_dim = obs_dim
        self.token_dim = token_dim
        self.action_dim = action_dim
        self.net = mlp(obs_dim + token_dim, hidden_dims, action_dim, activation)
        with torch.no_grad():
            self.net[-1].weight.mul_(0.01)
            self.net[-1].bias.zero_()
        self.log_std = nn.Parameter(torch.full((action_dim,), math.log(init_std)))

    def forward(self, proprio: Tensor, s_int: Tensor) -> tuple[Tensor, Tensor]:
        """proprio ``[.., obs_dim]``, s_int ``[.., D]`` -> (loc, scale), each ``[.., A]``."""
        check_trailing("proprio", proprio, (self.obs_dim,))
        check_trailing("s_int", s_int, (self.token_dim,))
        loc = self.net(torch.cat((proprio, s_int), dim=-1))
        return loc, self.log_std.exp().expand_as(loc)


class CriticHead(nn.Module):
    """MLP([o_priv, s_int]) -> values ``[.., G]``: one per reward group (``split``, in
    ``reward_groups`` order) or one (``aggregate``, ``[.., 1]``). A shared backbone and one
    final linear layer ``value_out`` whose rows are the heads."""

    def __init__(
        self,
        priv_dim: int,
        token_dim: int,
        hidden_dims: Sequence[int],
        activation: str,
        critic_type: str,
        reward_groups: Sequence[str],
    ) -> None:
        super().__init__()
        if critic_type not in ("split", "aggregate"):
            raise ValueError(f"critic_type={critic_type!r}: use 'split' or 'aggregate'")
        if priv_dim <= 0:
            raise ValueError(f"priv_dim={priv_dim}: set it to the env's privileged width P")
        if len(set(reward_groups)) != len(reward_groups) or not reward_groups:
            raise ValueError(f"reward_groups={list(reward_groups)} must be unique and non-empty")
        if not hidden_dims:
            raise ValueError("hidden_dims must name at least one hidden layer")
        self.priv_dim = priv_dim
        self.token_dim = token_dim
        self.critic_type = critic_type
        self.reward_groups = tuple(reward_groups)
        full = mlp(priv_dim + token_dim, hidden_dims, 1, activation)
        self.backbone = nn.Sequential(*list(full)[:-1])  # ends with the activation
        self.value_out = nn.Linear(hidden_dims[-1], self.num_values)

    @property
    def num_values(self) -> int:
        """Output width: G (split) or 1 (aggregate)."""
        return len(self.reward_groups) if self.critic_type == "split" else 1

    def forward(self, privileged: Tensor, s_int: Tensor) -> Tensor:
        """privileged ``[.., P]``, s_int ``[.., D]`` -> ``[.., G]`` or ``[.., 1]``."""
        check_trailing("privileged", privileged, (self.priv_dim,))
        check_trailing("s_int", s_int, (self.token_dim,))
        return self.value_out(self.backbone(torch.cat((privileged, s_int), dim=-1)))

    @torch.no_grad()
    def extend_groups(self, reward_groups: Sequence[str]) -> None:
        """Re-shape the heads to ``reward_groups`` (must contain every current group): rows of
        existing groups are copied by name, new groups start with zero weight and bias (value 0).
        Aggregate critics only record the names (still one head). Replaces ``value_out``: build
        optimisers and losses after calling this."""
        new = tuple(reward_groups)
        missing = [g for g in self.reward_groups if g not in new]
        if missing or len(set(new)) != len(new):
            raise ValueError(
                f"reward_groups={list(new)} must be unique and keep every current group "
                f"{list(self.reward_groups)} (missing {missing})"
            )
        if self.critic_type == "split":
            old = self.value_out
            layer = nn.Linear(old.in_features, len(new)).to(old.weight.device, old.weight.dtype)
            layer.weight.zero_()
            layer.bias.zero_()
            for i, g in enumerate(new):
                if g in self.reward_groups:
                    j = self.reward_groups.index(g)
                    layer.weight[i] = old.weight[j]
                    layer.bias[i] = old.bias[j]
            self.value_out = layer
        self.reward_groups = new

    @torch.no_grad()
    def extend_privileged(self, priv_dim: int) -> None:
        """Widen the privileged input to ``priv_dim`` (>= current) for features appended at the
        end of o_priv; their input weights start at zero, so values are unchanged."""
        if priv_dim < self.priv_dim:
            raise ValueError(f"priv_dim={priv_dim} < current {self.priv_dim}; cannot shrink")
        if priv_dim == self.priv_dim:
            return
        old = self.backbone[0]
        layer = nn.Linear(priv_dim + self.token_dim, old.out_features)
        layer = layer.to(old.weight.device, old.weight.dtype)
        layer.weight.zero_()
        layer.weight[:, : self.priv_dim] = old.weight[:, : self.priv_dim]
        layer.weight[:, priv_dim:] = old.weight[:, self.priv_dim :]
        layer.bias.copy_(old.bias)
        self.backbone[0] = layer
        self.priv_dim = priv_dim
