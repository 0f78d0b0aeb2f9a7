"""Counter hashes: lowbias32 against a pure-Python reference, uniforms in range."""

import torch

from pgmt.hashing import hash32, hash32_, hash32_int, uniform, uniform_open


def _lowbias32(x: int) -> int:
    x &= 0xFFFFFFFF
    x ^= x >> 16
    x = (x * 0x7FEB352D) & 0xFFFFFFFF
    x ^= x >> 15
    x = (x * 0x846CA68B) & 0xFFFFFFFF
    return x ^ (x >> 16)


def test_hash32_matches_python_big_integers():
    xs = [0, 1, 2, 12345, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF, 0xDEADBEEF, 2**40 + 7]
    assert hash32(torch.tensor(xs, dtype=torch.long)).tolist() == [_lowbias32(x) for x in xs]


def test_hash32_int_is_hash32_of_one_value():
    xs = [0, 1, 12345, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF, 0xDEADBEEF, 2**40 + 7, 0x9E3779B1 * 9]
    assert [hash32_int(x) for x in xs] == hash32(torch.tensor(xs, dtype=torch.long)).tolist()


def test_hash32_leaves_its_input_and_hash32_inplace_agrees():
    xs = [0, 1, 12345, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF, 0xDEADBEEF, -1, 2**40 + 7, -(2**62)]
    x = torch.tensor(xs, dtype=torch.long)
    h = hash32(x)
    assert x.tolist() == xs  # the input is not modified by the in-place steps
    assert h.tolist() == [_lowbias32(v) for v in xs]
    low = x & 0xFFFFFFFF
    out = hash32_(low)
    assert out.data_ptr() == low.data_ptr() and out.tolist() == h.tolist()


def test_uniforms_cover_their_intervals():
    h = hash32(torch.arange(100_000, dtype=torch.long))
    u, v = uniform(h), uniform_open(h)
    assert u.min() >= 0.0 and u.max() < 1.0 and v.min() > 0.0 and v.max() < 1.0
    assert abs(u.mean().item() - 0.5) < 0.01  # 100k draws: std of the mean ~0.0009
    assert uniform(torch.tensor([0])).item() == 0.0
