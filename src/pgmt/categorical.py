"""Categorical draws by inverse CDF: one uniform per draw, no host read, graph-capturable.

(``torch.multinomial`` validates its weights, which may read them back on the host.) The
uniforms are the caller's, so a ``torch.compile``-d caller can draw them outside its graph
(dynamo does not trace generator arguments).
"""

from __future__ import annotations

import torch
from torch import Tensor


def draw(weights: Tensor, u: Tensor) -> Tensor:
    """One category index (long) per uniform of ``u [num]`` (in [0, 1)), for non-negative
    ``weights``.

    ``weights [K]``: ``num`` independent draws from one distribution -> ``[num]``.
    ``weights [num, K]``: one draw per row -> ``[num]``. Rows must not sum to zero (callers
    check that where their weights are built); a category of weight 0 is never drawn.
    """
    cdf = torch.cumsum(weights, dim=-1)
    total = cdf[..., -1:]
    if weights.dim() == 1:
        idx = torch.searchsorted(cdf, u * total, right=True)
    else:
        idx = torch.searchsorted(cdf, (u.unsqueeze(-1) * total).contiguous(), right=True)
        idx = idx.squeeze(-1)
    return idx.clamp_max(weights.shape[-1] - 1)
