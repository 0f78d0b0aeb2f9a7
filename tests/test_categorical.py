"""Inverse-CDF categorical draws: frequencies follow the weights, zero weights never drawn."""

import torch

from pgmt import categorical


def test_frequencies_follow_the_weights():
    w = torch.tensor([0.0, 1.0, 3.0, 0.0, 6.0])
    g = torch.Generator().manual_seed(0)
    idx = categorical.draw(w, torch.rand(200_000, generator=g))
    freq = torch.bincount(idx, minlength=5).double() / idx.numel()
    expected = (w / w.sum()).double()
    # 4 standard errors of a binomial share at n = 200k
    tol = 4 * torch.sqrt(expected * (1 - expected) / idx.numel()) + 1e-12
    assert torch.all((freq - expected).abs() <= tol), (freq, expected)
    assert freq[0] == 0 and freq[3] == 0


def test_one_draw_per_row():
    w = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 2.0], [0.0, 5.0, 0.0]]).repeat(1000, 1)
    idx = categorical.draw(w, torch.rand(w.shape[0], generator=torch.Generator().manual_seed(1)))
    assert idx.shape == (3000,)
    assert torch.equal(idx, torch.tensor([0, 2, 1]).repeat(1000))


def test_uniforms_map_to_the_category_whose_cdf_interval_holds_them():
    # cumulative weights 0, 1, 4, 4, 10 of a total 10: category k owns [cdf[k-1], cdf[k]) / 10
    w = torch.tensor([0.0, 1.0, 3.0, 0.0, 6.0])
    u = torch.tensor([0.0, 0.0999, 0.1, 0.3999, 0.4, 0.9999])
    assert categorical.draw(w, u).tolist() == [1, 1, 2, 2, 4, 4]
