"""`pgmt.memo.device_constant`: built once eagerly; inside compiled code built, never stored."""

import torch
from torch._dynamo.utils import counters

from pgmt.memo import device_constant


def test_built_once_and_shared():
    cache, calls = {}, []

    def build():
        calls.append(1)
        return torch.arange(3)

    a, b = device_constant(cache, "k", build), device_constant(cache, "k", build)
    assert a is b and len(calls) == 1 and cache["k"] is a


def test_compiled_callers_fold_it_without_storing_or_recompiling():
    cache: dict = {}

    def scaled(x):
        return x * device_constant(cache, "scale", lambda: torch.tensor([1.0, 2.0, 3.0]))

    counters.clear()
    f = torch.compile(scaled, backend="eager", fullgraph=True)
    x = torch.ones(3)
    assert f(x).tolist() == [1.0, 2.0, 3.0] and f(2 * x).tolist() == [2.0, 4.0, 6.0]
    assert cache == {}  # nothing stored from inside the graph
    assert counters["stats"]["unique_graphs"] == 1  # the second call reused the first trace
