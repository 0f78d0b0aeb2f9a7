"""Categorical draws by inverse CDF: one uniform per draw, no host read, graph-capturable.

(``torch.multinomial`` validates its weights, which may read them back on the host.)
"""

from __future__ import annotations

import torch
from torch import Tensor


def draw(weights: Tensor, num: int, generator: torch.Generator | None = None) -> Tensor:
    """``num`` category indices (long) for non-negative ``weights``.

    ``weights [K]``: ``num`` independent draws from one distribution -> ``[num]``.
    ``weights [num, K]``: one draw per row -> ``[num]``. Rows must not sum to zero (callers
    check that where their weights are built); a category of weight 0 is never drawn.
    """
    cdf = torch.cumsum(weights, dim=-1)
    total = cdf[..., -1:]
    u = torch.rand(num, device=weights.device, generator=generator)
    if weights.dim() == 1:
        idx = torch.searchsorted(cdf, u * total, right=True)
    else:
        idx = torch.searchsorted(cdf, (u.unsqueeze(-1) * total).contiguous(), right=True)
        idx = idx.squeeze(-1)
    return idx.clamp_max(weights.shape[-1] - 1)
