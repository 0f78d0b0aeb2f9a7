"""Intent Fusion Module (IFM): s_hist attends over [s_hist; reference tokens; terrain tokens]."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from pgmt.models._utils import check_trailing, flat
from pgmt.models.attention import MultiHeadCrossAttention, rope_cos_sin, rope_inverse_frequencies


def reference_positions(num_ref_frames: int) -> Tensor:
    """RoPE positions of the reference tokens: their offsets 2^k - 1 in control steps, ``[K]``."""
    return 2.0 ** torch.arange(num_ref_frames, dtype=torch.float64) - 1.0


class IntentFusion(nn.Module):
    """RoPE multi-head cross-attention -> the intent token s_int ``[.., token_dim]``.

    Query: s_hist at RoPE position 0. Keys/values, in this order: s_hist (position 0), the K
    reference frames projected 61 -> token_dim (positions 2^k - 1, the frames' offsets in control
    steps), then the terrain tokens (position 0: the map is observed now). Since the query sits
    at 0, a key's rotation is its offset from the present.

    Perception injection: with ``num_terrain_tokens > 0`` each head scales the unnormalised
    attention weights of the terrain tokens by a gate g_h = max(gamma_h, 0) (= a logit bias
    log g_h); g_h = 1 is plain attention over all tokens (the paper's IFM), g_h = 0 exactly the
    stage-1 output. ``terrain_gate_mode``: ``scheduled`` (a buffer the trainer sets, see
    `PGMTPolicy.training_schedule`; 0 at the start), ``open`` (a buffer of ones) or
    ``learned`` (a parameter from ``terrain_gate_init`` that gets a gradient even at 0, see
    `attention.weighted_softmax_attention`; the clamp passes gradients straight through, so a
    gate pushed below 0 stays closed but can reopen).
    """

    def __init__(
        self,
        token_dim: int,
        num_heads: int,
        ref_dim: int,
        num_ref_frames: int,
        num_terrain_tokens: int,
        rope_base: float,
        terrain_gate_init: float,
        terrain_gate_mode: str = "learned",
    ) -> None:
        super().__init__()
        if terrain_gate_init < 0:
            raise ValueError(f"terrain_gate_init={terrain_gate_init} must be >= 0")
        if terrain_gate_mode not in ("scheduled", "learned", "open"):
            raise ValueError(f"terrain_gate_mode={terrain_gate_mode!r}: scheduled, learned, open")
        self.terrain_gate_mode = terrain_gate_mode
        self.token_dim = token_dim
        self.num_heads = num_heads
        self.ref_dim = ref_dim
        self.num_ref_frames = num_ref_frames
        self.num_terrain_tokens = num_terrain_tokens
        self.ref_proj = nn.Linear(ref_dim, token_dim)
        self.attention = MultiHeadCrossAttention(token_dim, token_dim, token_dim, num_heads)
        head_dim = token_dim // num_heads
        inv_freq = rope_inverse_frequencies(head_dim, rope_base)
        kv_pos = torch.cat(
            (
                torch.zeros(1, dtype=torch.float64),
                reference_positions(num_ref_frames),
                torch.zeros(num_terrain_tokens, dtype=torch.float64),
            )
        )  # [1 + K + n]
        q_cos, q_sin = rope_cos_sin(torch.zeros(1), inv_freq)
        kv_cos, kv_sin = rope_cos_sin(kv_pos, inv_freq)
        self.register_buffer("kv_positions", kv_pos.float(), persistent=False)
        self.register_buffer("q_cos", q_cos, persistent=False)
        self.register_buffer("q_sin", q_sin, persistent=False)
        self.register_buffer("kv_cos", kv_cos, persistent=False)
        self.register_buffer("kv_sin", kv_sin, persistent=False)
        if num_terrain_tokens == 0:
            self.terrain_gate = None
        elif terrain_gate_mode == "learned":
            self.terrain_gate = nn.Parameter(torch.full((num_heads,), float(terrain_gate_init)))
        else:  # the same state-dict entry, set from outside (scheduled) or fixed open
            start = 1.0 if terrain_gate_mode == "open" else 0.0
            self.register_buffer("terrain_gate", torch.full((num_heads,), start))

    def key_weight(self) -> Tensor | None:
        """Per-head, per-key weights ``[H, 1 + K + n]`` (1 for s_hist and references, the gate
        for terrain tokens), or None without terrain tokens."""
        if self.terrain_gate is None:
            return None
        gate = self.terrain_gate
        # Value max(gate, 0), gradient as if unclamped (straight-through): a gate pushed below
        # zero acts as closed but can still reopen when the terrain becomes useful.
        gate = gate + (gate.clamp_min(0.0) - gate).detach() if gate.requires_grad else gate
        g = gate[:, None].expand(-1, self.num_terrain_tokens)
        ones = g.new_ones(self.num_heads, 1 + self.num_ref_frames)
        return torch.cat((ones, g), dim=1)

    def forward(
        self, s_hist: Tensor, reference: Tensor, terrain_tokens: Tensor | None = None
    ) -> Tensor:
        """s_hist ``[.., D]``, reference ``[.., K, ref_dim]``, terrain_tokens ``[.., n, D]``
        (required iff built with n > 0) -> s_int ``[.., D]``."""
        batch = check_trailing("s_hist", s_hist, (self.token_dim,))
        rb = check_trailing("reference", reference, (self.num_ref_frames, self.ref_dim))
        if rb != batch:
            raise ValueError(f"reference batch {tuple(rb)} != s_hist batch {tuple(batch)}")
        s = flat(s_hist, batch, 1)[:, None, :]  # [B, 1, D]
        tokens = [s, self.ref_proj(flat(reference, batch, 2))]  # [B, 1, D], [B, K, D]
        if self.num_terrain_tokens > 0:
            if terrain_tokens is None:
                raise ValueError("this IFM was built with terrain tokens; pass terrain_tokens")
            tb = check_trailing(
                "terrain_tokens", terrain_tokens, (self.num_terrain_tokens, self.token_dim)
            )
            if tb != batch:
                raise ValueError(f"terrain_tokens batch {tuple(tb)} != s_hist batch {tuple(batch)}")
            tokens.append(flat(terrain_tokens, batch, 2))
        elif terrain_tokens is not None:
            raise ValueError("this IFM has no terrain tokens (stage 1); build it with n > 0")
        kv = torch.cat(tokens, dim=1)  # [B, 1 + K + n, D]
        out = self.attention(
            s,
            kv,
            query_rope=(self.q_cos, self.q_sin),
            kv_rope=(self.kv_cos, self.kv_sin),
            key_weight=self.key_weight(),
        )  # [B, 1, D]
        return out.reshape(*batch, self.token_dim)
