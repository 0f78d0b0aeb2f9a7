"""TorchRL's step + native auto-reset + ``step_mdp`` for `TrackingEnv`'s fixed keys, without
TorchRL's generic key-tree walks (the same tensordicts out)."""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor

# root entries step_mdp drops (TorchRL: "next", the done keys, the reward, the reset flag)
_STEP_MDP_EXCLUDED = frozenset(("next", "done", "terminated", "truncated", "reward", "_reset"))


class FastAutoresetMixin:
    """`TrackingEnv`'s ``_step_and_maybe_reset`` and TorchRL's auto-reset hook; anything
    unusual takes ``EnvBase``'s own path."""

    def _step_and_maybe_reset(
        self, tensordict: TensorDictBase
    ) -> tuple[TensorDictBase, TensorDictBase]:
        """TorchRL's ``step`` + native auto-reset + ``step_mdp`` for this env's fixed keys,
        without TorchRL's generic key-tree walks (same tensordicts; ~0.3 ms less per step at 64
        worlds on the CPU). Anything unusual (another tensordict type or device, a partial
        step ``_step``, a preset ``next``, an ``is_init`` key, post-step hooks, type checks)
        takes `EnvBase`'s own path."""
        keys = tensordict.keys()
        if (
            type(tensordict) is not TensorDict
            or tensordict.device != self.device
            or tensordict.batch_size != self.batch_size
            or "obs" not in keys
            or "next" in keys
            or "_step" in keys
            or "is_init" in keys
            or self._post_step_mdp_hooks is not None
            or self.run_type_checks
        ):
            return super()._step_and_maybe_reset(tensordict)
        # EnvBase.step: _step's output has the specs' shapes and every done key already, so
        # _step_proc_data would change nothing
        next_td = self._step(tensordict)
        tensordict._set_str("next", next_td, validated=True, inplace=False)
        reset_obs = self._native_autoreset_set_invalid_next_observation(tensordict)
        # step_mdp: the root's entries but next, done keys, reward, _reset; then next's
        # observations (here: the reset observations) and zeroed done flags
        out = tensordict.empty()
        for key, value in tensordict.items():
            if key in _STEP_MDP_EXCLUDED:
                continue
            if key == "obs":
                value = value.copy()
                for obs_key, obs in reset_obs.items():
                    value._set_str(obs_key[1], obs, validated=True, inplace=False)
            elif isinstance(value, TensorDictBase):
                value = value.copy()
            out._set_str(key, value, validated=True, inplace=False)
        for key in ("done", "terminated", "truncated"):
            out._set_str(key, torch.zeros_like(next_td.get(key)), validated=True, inplace=False)
        return tensordict, out

    def _native_autoreset_set_invalid_next_observation(self, tensordict: TensorDictBase) -> dict:
        """TorchRL's hook (same values): the ``next`` observations for the root, and NaN in
        ``next`` in the rows of done envs. On the CPU a step in which no env is done skips the
        masking (the ``next`` observations would come out unchanged), and otherwise ``next``
        gets a copy with the done rows filled (TorchRL: a copy for the root and a ``where``
        pass over every element); a sync-free env runs TorchRL's own."""
        if self.sync_free:
            return super()._native_autoreset_set_invalid_next_observation(tensordict)
        next_td = tensordict.get("next")
        done = None
        for key in self.done_keys:
            value = next_td.get(key)
            done = value if done is None else done | value
        if done is None:
            return {}
        ids = done.reshape(done.shape[0], -1).any(-1).nonzero().squeeze(-1)
        out = {}  # the root gets the tensors themselves (fresh each step, never written in place)
        for key in self._observation_keys_step_mdp:
            obs = next_td.get(key, None)
            if isinstance(obs, Tensor):
                out[key] = obs
                if ids.numel():
                    fill = math.nan if obs.is_floating_point() else 0
                    next_td.set(key, obs.clone().index_fill_(0, ids, fill))
        return out
