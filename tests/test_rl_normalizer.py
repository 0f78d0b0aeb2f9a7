"""Running observation statistics: merged batches equal the statistics of all samples."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule

from pgmt.rl.normalizer import NormalizedModule, ObservationNormalizer


def _td(x: torch.Tensor, y: torch.Tensor) -> TensorDict:
    return TensorDict({"obs": {"a": x, "b": y}}, batch_size=x.shape[:2])


def test_merged_batches_match_float64_moments():
    g = torch.Generator().manual_seed(0)
    norm = ObservationNormalizer({("obs", "a"): (3,), ("obs", "b"): (2, 2)})
    xs, ys = [], []
    for k in range(3):
        x = torch.randn(4, 5, 3, generator=g) * (k + 1) + 3.0
        y = torch.randn(4, 5, 2, 2, generator=g) - 2.0
        norm.update(_td(x, y))
        xs.append(x.reshape(-1, 3))
        ys.append(y.reshape(-1, 2, 2))
    x_all = torch.cat(xs).double()
    y_all = torch.cat(ys).double()
    assert norm.count(("obs", "a")) == 60
    torch.testing.assert_close(norm.obs__a__mean, x_all.mean(0))
    torch.testing.assert_close(norm.obs__a__var, x_all.var(0, correction=0))
    torch.testing.assert_close(norm.obs__b__var, y_all.var(0, correction=0))
    out = norm.normalize(_td(xs[0].reshape(4, 5, 3), ys[0].reshape(4, 5, 2, 2)))
    expected = (xs[0].double() - x_all.mean(0)) / x_all.var(0, correction=0).sqrt()  # std > floor
    torch.testing.assert_close(out["obs", "a"].reshape(-1, 3), expected.float())


def test_update_skips_non_finite_samples_and_normalize_keeps_input():
    norm = ObservationNormalizer({("obs", "a"): (1,), ("obs", "b"): (1,)})
    x = torch.tensor([[[1.0], [float("nan")], [3.0]]])  # [1, 3, 1]
    y = torch.tensor([[[0.0], [5.0], [2.0]]])
    td = _td(x, y)
    norm.update(td)
    assert (
        norm.count(("obs", "b")) == 2
    )  # the NaN sample (native auto-reset) is dropped in every key
    torch.testing.assert_close(norm.obs__a__mean, torch.tensor([2.0], dtype=torch.float64))
    torch.testing.assert_close(norm.obs__b__mean, torch.tensor([1.0], dtype=torch.float64))
    out = norm.normalize(td)
    assert out is not td and torch.equal(td["obs", "b"], y)  # raw observations untouched
    state = norm.state_dict()
    fresh = ObservationNormalizer({("obs", "a"): (1,), ("obs", "b"): (1,)})
    fresh.load_state_dict(state)
    torch.testing.assert_close(fresh.normalize(td)["obs", "b"], out["obs", "b"])


def test_normalized_module_feeds_normalised_inputs_and_writes_only_outputs():
    norm = ObservationNormalizer({("obs", "a"): (1,)})
    norm.update(TensorDict({"obs": {"a": torch.tensor([[1.0], [3.0]])}}, batch_size=[2]))
    identity = TensorDictModule(lambda x: x * 1.0, in_keys=[("obs", "a")], out_keys=["seen"])
    td = TensorDict({"obs": {"a": torch.tensor([[1.0], [3.0]])}}, batch_size=[2])
    NormalizedModule(norm, identity)(td)
    # mean 2, std 1 (above the floor): x - 2
    torch.testing.assert_close(td["seen"], torch.tensor([[-1.0], [1.0]]))
    torch.testing.assert_close(td["obs", "a"], torch.tensor([[1.0], [3.0]]))
    two = TensorDictModule(lambda x: (x + 1.0, x - 1.0), in_keys=[("obs", "a")],
                           out_keys=["kept", ("latent", "dropped")])  # fmt: skip
    for normalizer in (norm, None):
        td = TensorDict({"obs": {"a": torch.tensor([[1.0], [3.0]])}}, batch_size=[2])
        NormalizedModule(normalizer, two, out_keys=["kept"])(td)
        assert set(td.keys(True, True)) == {("obs", "a"), "kept"}
    with pytest.raises(ValueError, match=r"out_keys \['action'\] are not outputs"):
        NormalizedModule(norm, two, out_keys=["action"])


def test_load_matching_keeps_shared_keys_and_starts_new_ones_fresh():
    old = ObservationNormalizer({("obs", "a"): (2,)})
    old.update(TensorDict({"obs": {"a": torch.randn(8, 2) + 5.0}}, batch_size=[8]))
    new = ObservationNormalizer({("obs", "a"): (2,), ("obs", "c"): (3,)})
    loaded = new.load_matching(old.state_dict())
    assert sorted(loaded) == ["obs__a__count", "obs__a__mean", "obs__a__var", "rule"]
    torch.testing.assert_close(new.obs__a__mean, old.obs__a__mean)
    assert new.count(("obs", "a")) == 8 and new.count(("obs", "c")) == 0


def test_normalize_follows_every_change_of_the_statistics():
    """The per-dtype mean and scale are kept between calls, never past a change: an update, a
    state-dict load, a move. Each result equals the formula on the current statistics."""

    def formula(norm, x):
        mean, var = norm.obs__a__mean, norm.obs__a__var
        floor, eps, clip = norm.rule.tolist()
        scale = (var.sqrt().clamp_min(floor) + eps).to(x.dtype)
        return ((x - mean.to(x.dtype)) / scale).clamp(-clip, clip)

    g = torch.Generator().manual_seed(1)
    norm = ObservationNormalizer({("obs", "a"): (3,)})
    x = torch.randn(2, 4, 3, generator=g)
    td = TensorDict({"obs": {"a": x}}, batch_size=[2, 4])

    def check():
        assert torch.equal(norm.normalize(td)["obs", "a"], formula(norm, x))

    check()  # fresh: mean 0, var 1
    norm.update(TensorDict({"obs": {"a": torch.randn(16, 3, generator=g) * 3 + 1}}, [16]))
    check()
    other = ObservationNormalizer({("obs", "a"): (3,)})
    other.update(TensorDict({"obs": {"a": torch.randn(16, 3, generator=g) - 4}}, [16]))
    norm.load_state_dict(other.state_dict())
    check()
    norm.load_matching(ObservationNormalizer({("obs", "a"): (3,)}).state_dict())
    check()  # back to mean 0, var 1
    norm.update(TensorDict({"obs": {"a": torch.randn(16, 3, generator=g) * 1.3 + 7}}, [16]))
    check()
    norm.half()  # a move (here of dtype, which also rounds the statistics): new buffers
    check()
    td64 = TensorDict({"obs": {"a": x.double()}}, batch_size=[2, 4])  # one entry per dtype
    assert torch.equal(norm.normalize(td64)["obs", "a"], formula(norm, x.double()))
    check()


def test_normalize_converts_the_statistics_once():
    from torch.utils._python_dispatch import TorchDispatchMode

    class Ops(TorchDispatchMode):
        def __init__(self):
            super().__init__()
            self.names = []

        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            self.names.append(str(func.overloadpacket))
            return func(*args, **(kwargs or {}))

    norm = ObservationNormalizer({("obs", "a"): (3,), ("obs", "b"): (2, 2)})
    td = _td(torch.randn(4, 5, 3), torch.randn(4, 5, 2, 2))
    norm.normalize(td)
    with Ops() as ops:
        norm.normalize(td)
    # a subtraction, a division and the clip per key; no casts, no square roots
    assert sorted(ops.names) == ["aten.clamp"] * 2 + ["aten.div"] * 2 + ["aten.sub"] * 2


def test_a_feature_that_never_varied_is_divided_by_the_floor_and_clipped():
    """A zero-variance feature (the built-in set's wrist before this rule): 0.8 rad arrives as
    0.8 / 0.05 = 16 sigmas, clipped to 10; a normal feature is untouched by floor and clip."""
    norm = ObservationNormalizer({("obs", "a"): (2,)}, std_floor=0.05, clip=10.0)
    data = torch.stack([torch.zeros(64), torch.linspace(-1.0, 1.0, 64)], dim=-1)
    norm.update(TensorDict({"obs": {"a": data}}, [64]))
    assert float(norm.obs__a__var[0]) == 0.0
    x = torch.tensor([[0.8, 0.5], [0.04, -0.5]])
    z = norm.normalize(TensorDict({"obs": {"a": x}}, [2]))["obs", "a"]
    std1 = float(norm.obs__a__var[1].sqrt())
    torch.testing.assert_close(z, torch.tensor([[10.0, 0.5 / std1], [0.8, -0.5 / std1]]))
    mean, divisor = norm.shift_scale(("obs", "a"), torch.float32)
    assert float((0.8 - mean[0]) / divisor[0]) == pytest.approx(16.0)  # before the clip
    legacy = ObservationNormalizer({("obs", "a"): (2,)})
    state = norm.state_dict()
    del state["rule"]  # a checkpoint written before the rule was saved
    legacy.load_state_dict(state)
    assert legacy.rule.tolist() == [0.0, 0.01, float("inf")]
    z_old = legacy.normalize(TensorDict({"obs": {"a": x}}, [2]))["obs", "a"]
    assert float(z_old[0, 0]) == pytest.approx(80.0)  # (0.8 - 0) / (0 + 0.01): the old blow-up


def test_the_rule_is_validated():
    with pytest.raises(ValueError, match="std_floor"):
        ObservationNormalizer({("obs", "a"): (1,)}, std_floor=0.0, eps=0.0)
