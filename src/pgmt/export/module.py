"""The acting policy of a checkpoint as one plain ``nn.Module`` over named tensors, for export.

``DeployedPolicy(proprio, history, reference[, elevation])`` normalises the observations with
the checkpoint's statistics and runs the actor's deterministic TensorDict modules (history
attention, terrain encoder, IFM, actor head) in their order on a plain dict keyed as the
TensorDicts are, then returns the Gaussian's mean: the action `load_eval_policy`'s module
takes under ``ExplorationType.DETERMINISTIC``. No TensorDict is built, so tracers see tensors
and ``nn.Module`` calls only.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from tensordict.utils import NestedKey
from torch import Tensor, nn

from pgmt.rl.normalizer import NormalizedModule

INPUT_ORDER = ("proprio", "history", "reference", "elevation")
"""Graph inputs in this order (the layout's); any other input the actor reads follows them."""
ACTION_MEAN_KEY = "loc"
"""The actor's Gaussian mean (IndependentNormal without tanh: the deterministic action)."""


def _leaf_modules(module) -> list[TensorDictModule]:
    """The TensorDictModules of a (nested) TensorDictSequential, in execution order."""
    if isinstance(module, TensorDictSequential):
        return [leaf for part in module.module for leaf in _leaf_modules(part)]
    if type(module) is TensorDictModule:
        return [module]
    raise TypeError(
        f"cannot export a {type(module).__name__} inside the actor: only TensorDictModule and "
        "TensorDictSequential parts are supported"
    )


def _input_name(key: NestedKey) -> str:
    return key[-1] if isinstance(key, tuple) else key


class DeployedPolicy(nn.Module):
    """Raw observations ``[B, ...]`` (``input_names`` order) -> action mean ``[B, 29]``.

    Args:
        acting: the normalised actor of a checkpoint (`pgmt.build.load_eval_policy`).
    """

    def __init__(self, acting: NormalizedModule) -> None:
        super().__init__()
        det = acting.module.det_part  # encoder + actor head, before the distribution
        if ACTION_MEAN_KEY not in det.out_keys:
            raise ValueError(f"the actor writes {det.out_keys}, no mean {ACTION_MEAN_KEY!r}")
        leaves = _leaf_modules(det)
        self.nets = nn.ModuleList(leaf.module for leaf in leaves)
        # (keys read, keys written) of each net, in order
        self.wiring = [(list(leaf.in_keys), list(leaf.out_keys)) for leaf in leaves]
        produced = {k for _, written in self.wiring for k in written}
        self.input_keys: list[NestedKey] = []
        for read, _ in self.wiring:
            self.input_keys += [k for k in read if k not in produced and k not in self.input_keys]
        rank = {name: i for i, name in enumerate(INPUT_ORDER)}
        self.input_keys.sort(key=lambda k: rank.get(_input_name(k), len(rank)))  # stable
        self.input_names = [_input_name(k) for k in self.input_keys]
        norm = acting.normalizer
        self.normalized_keys = [k for k in self.input_keys if norm is not None and k in norm.keys]
        self.clip = None
        for i, key in enumerate(self.normalized_keys):
            shift, scale = norm.shift_scale(key, torch.float32)
            self.register_buffer(f"shift_{i}", shift.detach().clone())
            self.register_buffer(f"scale_{i}", scale.detach().clone())
        if self.normalized_keys:
            clip = float(norm.rule[2])
            self.clip = None if clip == float("inf") else clip

    def normalize(self, key: NestedKey, x: Tensor) -> Tensor:
        """``x`` as the actor sees it: the checkpoint's normalisation rule for ``key``."""
        if key not in self.normalized_keys:
            return x
        i = self.normalized_keys.index(key)
        z = (x - getattr(self, f"shift_{i}")) / getattr(self, f"scale_{i}")
        return z if self.clip is None else z.clamp(-self.clip, self.clip)

    def forward(self, *observations: Tensor) -> Tensor:
        if len(observations) != len(self.input_keys):
            raise TypeError(f"expected inputs {self.input_names}, got {len(observations)} tensors")
        pairs = zip(self.input_keys, observations, strict=True)
        values = {key: self.normalize(key, x) for key, x in pairs}
        for net, (read, written) in zip(self.nets, self.wiring, strict=True):
            out = net(*(values[k] for k in read))
            values.update(zip(written, out if isinstance(out, tuple) else (out,), strict=True))
        return values[ACTION_MEAN_KEY]
