"""Observation normalisation with running mean and variance, as TensorDict modules.

Statistics are frozen while a batch is collected and trained on, so the log-probabilities of
the collected actions stay valid; :meth:`ObservationNormalizer.update` merges a batch's moments
afterwards (all-reduced over ranks when ``torch.distributed`` is initialised).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.distributed as dist
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn


def _key_name(key: NestedKey) -> str:
    return ".".join(key) if isinstance(key, tuple) else str(key)


# the rule checkpoints written before the floor and clip existed were trained with
LEGACY_RULE = (0.0, 1e-2, float("inf"))  # (std_floor, eps, clip): (x - mean) / (std + 1e-2)


class ObservationNormalizer(nn.Module):
    """Per-element running mean/variance of selected observation keys.

    ``normalize`` maps ``x`` to ``clamp((x - mean) / (max(std, std_floor) + eps), ±clip)``. The
    rule is a buffer saved with the statistics, so a checkpoint normalises as it was trained
    (one written before the rule was saved loads as `LEGACY_RULE`).

    Args:
        feature_shapes: ``{key: shape}`` with the per-sample shape of each observation
            (batch dims excluded), e.g. ``{("obs", "proprio"): (96,)}``.
        std_floor: smallest spread a feature is divided by (in the feature's units): a
            feature the training data never moved (a joint no clip uses, flat-ground heights)
            would otherwise turn any later change into tens of sigmas.
        clip: bound on every normalised value (sigmas): what an input unlike any seen in
            training can do to the network.
        eps: added to the divisor (rsl_rl's convention; kept for the legacy rule).
    """

    def __init__(
        self,
        feature_shapes: dict[NestedKey, Sequence[int]],
        std_floor: float = 0.05,
        clip: float = 10.0,
        eps: float = 0.0,
    ) -> None:
        super().__init__()
        if not feature_shapes:
            raise ValueError("ObservationNormalizer needs at least one key in feature_shapes")
        if not (std_floor >= 0 and eps >= 0 and clip > 0) or std_floor + eps <= 0:
            raise ValueError(
                f"normaliser rule std_floor={std_floor}, eps={eps}, clip={clip}: need "
                "std_floor >= 0, eps >= 0 with one of them > 0, and clip > 0"
            )
        self.keys: list[NestedKey] = list(feature_shapes)
        self._names = {key: _key_name(key).replace(".", "__") for key in self.keys}
        for key, shape in feature_shapes.items():
            name = self._names[key]
            self.register_buffer(f"{name}__mean", torch.zeros(tuple(shape), dtype=torch.float64))
            self.register_buffer(f"{name}__var", torch.ones(tuple(shape), dtype=torch.float64))
            self.register_buffer(f"{name}__count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("rule", torch.tensor([std_floor, eps, clip], dtype=torch.float64))
        self._scaled: dict = {}  # (key, dtype) -> (mean, divisor) in dtype; see `shift_scale`

    def _stats(self, key: NestedKey) -> tuple[torch.Tensor, torch.Tensor]:
        name = self._names[key]
        return getattr(self, f"{name}__mean"), getattr(self, f"{name}__var")

    def count(self, key: NestedKey) -> float:
        """Number of samples merged into the statistics of ``key``."""
        return getattr(self, f"{self._names[key]}__count").item()

    def load_matching(self, state: dict[str, torch.Tensor]) -> list[str]:
        """Load the statistics of the keys ``state`` shares with this normaliser (same shapes)
        and its rule (the legacy one where ``state`` has none).

        For a new stage that adds observations: shared keys keep their statistics, new keys
        start fresh, and the weights trained on them see their inputs scaled as before.
        Returns the buffer names loaded.
        """
        state = _with_rule(dict(state))
        own = self.state_dict()
        loaded = [k for k, v in state.items() if k in own and own[k].shape == v.shape]
        self.load_state_dict({**own, **{k: state[k] for k in loaded}})
        return loaded

    def shift_scale(self, key: NestedKey, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
        """``(mean, max(std, std_floor) + eps)`` of ``key`` in ``dtype`` (``normalize`` maps x
        to their clipped quotient), kept until the statistics change (`update`, a state-dict
        load, a move): the collector normalises every step."""
        cached = self._scaled.get((key, dtype))
        if cached is None:
            mean, var = self._stats(key)
            floor, eps, _ = self.rule
            cached = (mean.to(dtype), (var.sqrt().clamp_min(floor) + eps).to(dtype))
            self._scaled[(key, dtype)] = cached
        return cached

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs) -> None:
        self._scaled.clear()
        if prefix + "rule" not in state_dict:  # written before the rule was saved
            state_dict[prefix + "rule"] = torch.tensor(LEGACY_RULE, dtype=torch.float64)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def _apply(self, fn, recurse: bool = True):
        self._scaled.clear()
        return super()._apply(fn, recurse)

    def normalize(self, td: TensorDictBase) -> TensorDictBase:
        """A shallow copy of ``td`` with the selected keys normalised (input left untouched)."""
        out = td.copy()
        clip = self._clip_value()
        for key in self.keys:
            x = td.get(key)
            shift, scale = self.shift_scale(key, x.dtype)
            z = (x - shift) / scale
            out.set(key, z if clip is None else z.clamp(-clip, clip))
        return out

    def _clip_value(self) -> float | None:
        """The clip as a Python float (None: none), read from the buffer once per change."""
        cached = self._scaled.get("clip", False)
        if cached is False:
            c = float(self.rule[2])
            cached = None if c == float("inf") else c
            self._scaled["clip"] = cached
        return cached

    @torch.no_grad()
    def update(self, td: TensorDictBase) -> None:
        """Merge the moments of every sample in ``td`` (all batch dims) into the statistics.

        Samples with a non-finite entry in any selected key are skipped (native auto-reset
        writes NaN observations). Collective under ``torch.distributed``: every rank must call it.
        """
        batch_ndim = td.batch_dims
        valid = None
        for key in self.keys:
            x = td.get(key)
            ok = torch.isfinite(x).reshape(*x.shape[:batch_ndim], -1).all(-1)
            valid = ok if valid is None else valid & ok
        valid = valid.reshape(-1)
        parts = [valid.sum().to(torch.float64).reshape(1)]
        for key in self.keys:
            x = td.get(key)
            x = x.reshape(-1, *x.shape[batch_ndim:])[valid].to(torch.float64)
            parts += [x.sum(0).reshape(-1), (x * x).sum(0).reshape(-1)]
        moments = torch.cat(parts)
        if dist.is_available() and dist.is_initialized():
            dist.all_reduce(moments)
        n_b = moments[0]
        if n_b == 0:
            return
        self._scaled.clear()
        offset = 1
        for key in self.keys:
            mean, var = self._stats(key)
            count = getattr(self, f"{self._names[key]}__count")
            n_a = count.clone()
            total = n_a + n_b
            size = mean.numel()
            s1 = moments[offset : offset + size].reshape(mean.shape)
            s2 = moments[offset + size : offset + 2 * size].reshape(mean.shape)
            offset += 2 * size
            mean_b = s1 / n_b
            var_b = (s2 / n_b - mean_b * mean_b).clamp_min(0.0)
            delta = mean_b - mean
            new_mean = mean + delta * (n_b / total)
            m2 = var * n_a + var_b * n_b + delta * delta * (n_a * n_b / total)
            mean.copy_(new_mean)
            var.copy_(m2 / total if n_a > 0 else var_b)
            count.copy_(total)


def _with_rule(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    if "rule" not in state:
        state["rule"] = torch.tensor(LEGACY_RULE, dtype=torch.float64)
    return state


class NormalizedModule(TensorDictModuleBase):
    """Runs ``module`` on normalised observations; writes only ``out_keys`` back.

    The input tensordict keeps its raw observations (the collector stores those). Use it for
    the collector's policy and for evaluation/deployment; the PPO update normalises each
    minibatch itself and calls the bare modules. ``out_keys`` (default: all of ``module``'s)
    picks the outputs kept, e.g. the action and its log-prob without the encoder latents.
    """

    def __init__(
        self,
        normalizer: ObservationNormalizer | None,
        module: TensorDictModuleBase,
        out_keys: list | None = None,
    ):
        super().__init__()
        self.normalizer = normalizer
        self.module = module
        self.in_keys = list(module.in_keys)
        self.out_keys = list(module.out_keys) if out_keys is None else list(out_keys)
        unknown = [k for k in self.out_keys if k not in module.out_keys]
        if unknown:
            raise ValueError(f"out_keys {unknown} are not outputs of the module {module.out_keys}")

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        inputs = td.copy() if self.normalizer is None else self.normalizer.normalize(td)
        out = self.module(inputs)
        for key in self.out_keys:
            td.set(key, out.get(key))
        return td
