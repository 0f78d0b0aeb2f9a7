"""Small helpers shared by the policy modules: shape checks, MLPs, activations."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

_ACTIVATIONS = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh, "silu": nn.SiLU, "gelu": nn.GELU}


def activation(name: str) -> nn.Module:
    """A fresh activation module by name."""
    try:
        return _ACTIVATIONS[name]()
    except KeyError:
        raise ValueError(f"activation={name!r}: use one of {sorted(_ACTIVATIONS)}") from None


def mlp(in_dim: int, hidden_dims: Sequence[int], out_dim: int, act: str) -> nn.Sequential:
    """Linear layers ``in_dim -> hidden_dims... -> out_dim`` with ``act`` between them (none
    after the last)."""
    dims = [in_dim, *hidden_dims]
    layers: list[nn.Module] = []
    for a, b in zip(dims[:-1], dims[1:], strict=True):
        layers += [nn.Linear(a, b), activation(act)]
    layers.append(nn.Linear(dims[-1], out_dim))
    return nn.Sequential(*layers)


def check_trailing(name: str, x: Tensor, trailing: tuple[int, ...]) -> torch.Size:
    """Check ``x.shape[-len(trailing):] == trailing``; return the leading (batch) shape."""
    n = len(trailing)
    if x.dim() < n or tuple(x.shape[x.dim() - n :]) != trailing:
        raise ValueError(
            f"{name} has shape {tuple(x.shape)}; expected [..., {', '.join(map(str, trailing))}]"
        )
    return x.shape[: x.dim() - n]


def flat(x: Tensor, batch: torch.Size, trailing_dims: int) -> Tensor:
    """Reshape ``[*batch, *rest]`` to ``[prod(batch), *rest]`` (rest = last ``trailing_dims``)."""
    return x.reshape(math.prod(batch), *x.shape[x.dim() - trailing_dims :])
