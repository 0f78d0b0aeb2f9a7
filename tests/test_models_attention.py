"""RoPE and cross-attention numerics, checked against float64 reference formulas."""

import math

import pytest
import torch
import torch.nn.functional as F

from pgmt.models.attention import (
    MultiHeadCrossAttention,
    rope_cos_sin,
    rope_inverse_frequencies,
    rope_rotate,
    weighted_softmax_attention,
)

torch.manual_seed(0)


def _rope64(x, pos, base):
    """Reference RoPE in float64, pair by pair (channels i and i + d/2)."""
    d = x.shape[-1]
    out = x.clone()
    for i in range(d // 2):
        ang = pos * base ** (-2 * i / d)
        c, s = math.cos(ang), math.sin(ang)
        out[..., i] = x[..., i] * c - x[..., i + d // 2] * s
        out[..., i + d // 2] = x[..., i] * s + x[..., i + d // 2] * c
    return out


def test_rope_matches_pairwise_reference_and_keeps_norm():
    x = torch.randn(3, 4, 8, dtype=torch.float64)
    pos = torch.tensor([0.0, 1.0, 3.0, 7.0])
    cos, sin = rope_cos_sin(pos, rope_inverse_frequencies(8, 100.0))
    got = rope_rotate(x, cos.double(), sin.double())
    ref = torch.stack([_rope64(x[:, i], float(pos[i]), 100.0) for i in range(4)], dim=1)
    assert torch.allclose(got, ref, atol=1e-6)
    assert torch.allclose(got.norm(dim=-1), x.norm(dim=-1), atol=1e-6)


def test_rope_scores_depend_only_on_position_difference():
    inv = rope_inverse_frequencies(16, 10000.0)
    q, k = torch.randn(16, dtype=torch.float64), torch.randn(16, dtype=torch.float64)

    def score(pq, pk):
        cq, sq = rope_cos_sin(torch.tensor([pq]), inv)
        ck, sk = rope_cos_sin(torch.tensor([pk]), inv)
        return (
            rope_rotate(q[None], cq.double(), sq.double())
            @ rope_rotate(k[None], ck.double(), sk.double()).T
        ).item()

    assert score(0.0, 7.0) == pytest.approx(score(5.0, 12.0), abs=1e-5)
    assert score(0.0, 7.0) != pytest.approx(score(0.0, 3.0), abs=1e-3)


def test_weighted_attention_equals_logit_bias_and_subset_softmax():
    b, h, lq, lk, d = 5, 2, 1, 6, 8
    q, k, v = (torch.randn(b, h, n, d, dtype=torch.float64) for n in (lq, lk, lk))
    w = torch.rand(h, lk, dtype=torch.float64) + 0.1
    ref = F.scaled_dot_product_attention(q, k, v, attn_mask=w.log()[:, None, :])
    assert torch.allclose(weighted_softmax_attention(q, k, v, w), ref, atol=1e-10)
    # zero weight on the last two keys == attention over the first four only
    w0 = torch.ones(h, lk, dtype=torch.float64)
    w0[:, 4:] = 0
    ref0 = F.scaled_dot_product_attention(q, k[:, :, :4], v[:, :, :4])
    assert torch.allclose(weighted_softmax_attention(q, k, v, w0), ref0, atol=1e-10)


def test_weighted_attention_gradient_in_weight_is_finite_and_nonzero_at_zero():
    q, k, v = (torch.randn(3, 2, n, 4, dtype=torch.float64) for n in (1, 5, 5))
    g = torch.zeros(2, dtype=torch.float64, requires_grad=True)
    w = torch.cat((torch.ones(2, 3, dtype=torch.float64), g[:, None].expand(2, 2)), dim=1)
    weighted_softmax_attention(q, k, v, w).sum().backward()
    assert torch.isfinite(g.grad).all() and (g.grad.abs() > 1e-6).all()
    # analytic derivative at g = 0: d out / d g = sum_j e_j (v_j - out) / Z over the gated keys
    logits = (q @ k.transpose(-1, -2)) / 2.0
    e = logits.exp()
    z = e[..., :3].sum(-1, keepdim=True)
    out0 = (e[..., :3] / z) @ v[:, :, :3]
    dg = ((e[..., 3:] / z)[..., None] * (v[:, :, None, 3:] - out0[:, :, :, None])).sum(3)
    assert torch.allclose(g.grad, dg.sum((0, 2, 3)), atol=1e-9)


def _mhca64(m, q, kv):
    """Reference MHCA in float64: project, attend head by head, project out."""
    d = m.embed_dim
    Q = q @ m.q_proj.weight.T + m.q_proj.bias
    KV = kv @ m.kv_proj.weight.T + m.kv_proj.bias
    K, V = KV[..., :d], KV[..., d:]
    heads = []
    for hh in range(m.num_heads):
        sl = slice(m.head_dim * hh, m.head_dim * (hh + 1))
        a = torch.softmax(Q[..., sl] @ K[..., sl].transpose(1, 2) / m.head_dim**0.5, dim=-1)
        heads.append(a @ V[..., sl])
    return torch.cat(heads, -1) @ m.out_proj.weight.T + m.out_proj.bias


# (queries, keys): few queries over more keys fold (1 query over 7 keys: 1*5*(8+14) < 7*8*6);
# as many queries as keys project (7 over 7: 7*5*22 > 7*8*12)
@pytest.mark.parametrize(("lq", "lk", "folds"), [(1, 7, True), (2, 10, True), (7, 7, False)])
def test_mhca_matches_float64_reference(lq, lk, folds):
    m = MultiHeadCrossAttention(query_dim=6, kv_dim=5, embed_dim=8, num_heads=2).double()
    with torch.no_grad():
        m.kv_proj.bias.normal_()  # a key bias too, which the folded path drops
    assert m._folds(lq, lk, 5) == folds
    q = torch.randn(4, lq, 6, dtype=torch.float64)
    kv = torch.randn(4, lk, 5, dtype=torch.float64)
    got = m(q, kv)
    assert got.shape == (4, lq, 8)
    assert torch.allclose(got, _mhca64(m, q, kv), atol=1e-10)


def test_folded_attention_gives_the_projected_paths_gradients():
    """Same loss gradient in every parameter and input on both paths (float64)."""
    torch.manual_seed(1)
    m = MultiHeadCrossAttention(query_dim=96, kv_dim=96, embed_dim=128, num_heads=4).double()
    with torch.no_grad():
        m.kv_proj.bias.normal_()
    q = torch.randn(6, 1, 96, dtype=torch.float64, requires_grad=True)
    kv = torch.randn(6, 10, 96, dtype=torch.float64, requires_grad=True)
    target = torch.randn(6, 1, 128, dtype=torch.float64)
    grads = {}
    for folded in (True, False):
        m._folds = lambda *shape, folded=folded: folded
        m.zero_grad()
        q.grad = kv.grad = None
        projected = []
        hook = m.kv_proj.register_forward_hook(lambda *a, calls=projected: calls.append(1))
        (m(q, kv) - target).square().sum().backward()
        hook.remove()
        assert bool(projected) != folded  # the folded path never forms projected keys/values
        grads[folded] = [q.grad, kv.grad] + [p.grad for p in m.parameters()]
    for f, p in zip(grads[True], grads[False], strict=True):
        torch.testing.assert_close(f, p, rtol=1e-9, atol=1e-12)
    key_bias_grad = m.kv_proj.bias.grad[:128]  # softmax-invariant: zero on both paths
    assert key_bias_grad.abs().max() < 1e-12


def test_mhca_rejects_bad_config_and_half_rope():
    with pytest.raises(ValueError, match="divisible"):
        MultiHeadCrossAttention(4, 4, 10, 3)
    m = MultiHeadCrossAttention(4, 4, 8, 2)
    cs = rope_cos_sin(torch.zeros(1), rope_inverse_frequencies(4, 10.0))
    with pytest.raises(ValueError, match="both"):
        m(torch.randn(2, 1, 4), torch.randn(2, 3, 4), query_rope=cs)
