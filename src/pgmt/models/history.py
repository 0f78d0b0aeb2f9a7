"""History attention: o_t attends over the ten previous frames H_t -> s_hist."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from pgmt.models._utils import check_trailing, flat
from pgmt.models.attention import MultiHeadCrossAttention


class HistoryAttention(nn.Module):
    """Multi-head cross-attention with query o_t ``[.., obs_dim]`` and keys/values H_t
    ``[.., history_len, obs_dim]`` (oldest first) -> s_hist ``[.., token_dim]``.

    Each history slot adds a learned embedding ``[history_len, obs_dim]`` before the key/value
    projection, so attention weights and values know a frame's age (plain attention over a set
    would not).
    """

    def __init__(self, obs_dim: int, history_len: int, token_dim: int, num_heads: int) -> None:
        super().__init__()
        self.obs_dim = obs_dim
        self.history_len = history_len
        self.token_dim = token_dim
        self.slot_embedding = nn.Parameter(0.02 * torch.randn(history_len, obs_dim))
        self.attention = MultiHeadCrossAttention(obs_dim, obs_dim, token_dim, num_heads)

    def forward(self, proprio: Tensor, history: Tensor) -> Tensor:
        """proprio ``[.., obs_dim]``, history ``[.., history_len, obs_dim]`` ->
        ``[.., token_dim]``."""
        batch = check_trailing("proprio", proprio, (self.obs_dim,))
        hb = check_trailing("history", history, (self.history_len, self.obs_dim))
        if hb != batch:
            raise ValueError(f"proprio batch {tuple(batch)} != history batch {tuple(hb)}")
        q = flat(proprio, batch, 1)[:, None, :]  # [B, 1, obs_dim]
        kv = flat(history, batch, 2) + self.slot_embedding  # [B, L, obs_dim]
        out = self.attention(q, kv)  # [B, 1, D]
        return out.reshape(*batch, self.token_dim)
