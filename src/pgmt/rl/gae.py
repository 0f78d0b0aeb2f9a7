"""Generalised advantage estimation per reward group, and the group combination.

TorchRL conventions: ``terminated`` stops bootstrapping (the next value counts as 0), ``done``
(terminated or truncated) cuts the recursion; a truncated step bootstraps from the next value.
"""

from __future__ import annotations

import torch


def _expand_flag(flag: torch.Tensor, like: torch.Tensor, name: str) -> torch.Tensor:
    """[N, T, 1] or [N, T] bool flag -> float [N, T, G] matching ``like``."""
    if flag.dim() == like.dim() - 1:
        flag = flag.unsqueeze(-1)
    if flag.shape[:-1] != like.shape[:-1] or flag.shape[-1] not in (1, like.shape[-1]):
        raise ValueError(
            f"{name} has shape {tuple(flag.shape)}, reward/value {tuple(like.shape)}: "
            "expected [N, T, 1] (expanded over groups) or [N, T, G]"
        )
    return flag.expand_as(like).to(like.dtype)


def grouped_gae(
    reward: torch.Tensor,
    value: torch.Tensor,
    next_value: torch.Tensor,
    terminated: torch.Tensor,
    done: torch.Tensor,
    gamma: float,
    lmbda: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """GAE computed independently for each reward group.

    Args:
        reward: ``[N, T, G]`` reward of the step t -> t+1 per group.
        value: ``[N, T, G]`` V(s_t) per group.
        next_value: ``[N, T, G]`` V(s_{t+1}) per group (finite everywhere; see
            :func:`bootstrap_next_value`).
        terminated: ``[N, T, 1]`` bool, s_{t+1} is terminal (no bootstrap).
        done: ``[N, T, 1]`` bool, the episode ended at t+1 (terminated or truncated).
        gamma, lmbda: discount and GAE lambda.

    Returns:
        ``(advantage [N, T, G], value_target [N, T, G])`` with value_target = advantage + value.
    """
    if reward.dim() != 3 or value.shape != reward.shape or next_value.shape != reward.shape:
        raise ValueError(
            f"reward {tuple(reward.shape)}, value {tuple(value.shape)}, next_value "
            f"{tuple(next_value.shape)}: all must be [N, T, G] with the same shape"
        )
    not_terminated = 1.0 - _expand_flag(terminated, reward, "terminated")
    not_done = 1.0 - _expand_flag(done, reward, "done")
    delta = reward + gamma * not_terminated * next_value - value  # [N, T, G]
    advantage = torch.empty_like(delta)
    running = torch.zeros_like(delta[:, 0])  # [N, G]
    for t in range(reward.shape[1] - 1, -1, -1):
        running = delta[:, t] + gamma * lmbda * not_done[:, t] * running
        advantage[:, t] = running
    return advantage, advantage + value


def bootstrap_next_value(
    next_value: torch.Tensor, value: torch.Tensor, next_obs_valid: torch.Tensor
) -> torch.Tensor:
    """Replace V(s_{t+1}) where s_{t+1} was not observed.

    With native auto-reset TorchRL writes NaN into ``("next", obs)`` of done steps (the final
    observation is gone). Those entries bootstrap from V(s_t) instead, which matters only for
    truncated steps (a terminated step ignores the next value). ``next_obs_valid`` is ``[N, T]``.
    """
    valid = next_obs_valid.reshape(*next_obs_valid.shape, *([1] * (value.dim() - 2)))
    return torch.where(valid, next_value, value)


def normalize_and_combine(
    advantage: torch.Tensor,
    weights: torch.Tensor | None = None,
    eps: float = 1e-8,
    valid: torch.Tensor | None = None,
) -> torch.Tensor:
    """Normalise each group's advantage over the batch, then sum the groups.

    Args:
        advantage: ``[..., G]`` per-group advantage.
        weights: ``[G]`` weight per group (default: ones).
        valid: ``[...]`` bool, the samples the statistics are taken over (default: all); the
            others come out 0.

    Returns:
        ``[..., 1]`` combined advantage: sum_g w_g (A_g - mean A_g) / (std A_g + eps).
    """
    flat = advantage.reshape(-1, advantage.shape[-1])  # [M, G]
    if valid is not None:
        flat = flat[valid.reshape(-1)]
    mean = flat.mean(0)
    std = flat.std(0, correction=0) if flat.shape[0] > 1 else torch.ones_like(mean)
    normalized = (advantage - mean) / (std + eps)
    if valid is not None:
        normalized = torch.where(valid.unsqueeze(-1), normalized, 0.0)
    if weights is not None:
        if weights.shape != (advantage.shape[-1],):
            raise ValueError(
                f"weights shape {tuple(weights.shape)} != number of groups ({advantage.shape[-1]},)"
            )
        normalized = normalized * weights
    return normalized.sum(-1, keepdim=True)
