"""The PPO update: per-group advantages, TorchRL ClipPPOLoss, adaptive learning rate.

The critic's ``"state_value"`` is ``[.., G]`` (split: one head per reward group) or ``[.., 1]``
(aggregate: one value of the summed reward). The loss is built with ``functional=False`` so an
encoder shared by actor and critic stays one set of parameters (its gradient is the sum of the
policy and value gradients) and distributed gradient averaging sees plain parameters.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.objectives import ClipPPOLoss

from pgmt.rl.config import PPOConfig
from pgmt.rl.distributed import all_reduce_gradients, all_reduce_mean
from pgmt.rl.gae import bootstrap_next_value, grouped_gae, normalize_and_combine

VALUE_KEY = "state_value"
VALID_KEY = "sample_valid"  # [N, T] bool: the sample enters the update (compute_advantage)


def _finite_rows(td: TensorDictBase, keys: Sequence, batch_dims: int) -> torch.Tensor:
    """[*batch] bool: every float entry of ``keys`` is finite for that sample."""
    valid = torch.ones(td.batch_size, dtype=torch.bool, device=td.device)
    present = set(td.keys(True, True))
    for key in keys:
        if key not in present and (key,) not in present:
            continue
        x = td.get(key)
        if not x.is_floating_point():
            continue
        valid &= torch.isfinite(x).reshape(*x.shape[:batch_dims], -1).all(-1)
    return valid


@torch.no_grad()
def _values(
    critic: TensorDictModuleBase,
    td: TensorDictBase,
    chunk: int,
    transform: Callable[[TensorDictBase], TensorDictBase],
) -> torch.Tensor:
    """Critic output ``[M, V]`` over a flat ``[M]`` tensordict, evaluated in chunks (each
    chunk's inputs through ``transform`` first)."""
    inputs = td.select(*critic.in_keys)
    outs = [
        critic(transform(inputs[i : i + chunk].copy())).get(VALUE_KEY)
        for i in range(0, td.numel(), chunk)
    ]
    return torch.cat(outs, 0)


def _identity(td: TensorDictBase) -> TensorDictBase:
    return td


def _zero_nan(td: TensorDictBase) -> TensorDictBase:
    return td.apply(lambda x: torch.nan_to_num(x, nan=0.0) if x.is_floating_point() else x)


class PPOUpdate:
    """Owns the loss module, the optimiser and the adaptive learning rate.

    Args:
        actor: probabilistic actor (``get_dist``; the collector stored its action log-prob).
        critic: TensorDict module writing ``"state_value"`` ``[.., V]``.
        cfg: PPO hyper-parameters.
        reward_groups: names of the G reward groups (the env's ``reward_groups``).
        num_value_heads: V, the critic's output width: G (split) or 1 (aggregate).
        generator: CPU generator that shuffles minibatches (seed it for reproducible runs).
        critic_head: optional critic part after an encoder shared with the actor, reading the
            encoder outputs the actor writes (e.g. ``("latent", "s_int")``). The loss then
            runs the encoder once per minibatch (inside the actor's call; the head reads its
            fresh, differentiable outputs) instead of twice; same gradients. ``critic`` (the
            full critic) still computes the values for GAE.
        input_transform: applied to every chunk the critic reads and every minibatch the loss
            reads (e.g. observation normalisation), so the rollout is never copied whole.
    """

    def __init__(
        self,
        actor: TensorDictModuleBase,
        critic: TensorDictModuleBase,
        cfg: PPOConfig,
        reward_groups: Sequence[str],
        num_value_heads: int,
        generator: torch.Generator | None = None,
        critic_head: TensorDictModuleBase | None = None,
        input_transform: Callable[[TensorDictBase], TensorDictBase] | None = None,
    ) -> None:
        groups = tuple(reward_groups)
        self.input_transform = input_transform or _identity
        if num_value_heads not in (1, len(groups)):
            raise ValueError(
                f"critic has {num_value_heads} value heads but the env has {len(groups)} reward "
                f"groups {groups}: use {len(groups)} heads (split) or 1 (aggregate)"
            )
        unknown = set(cfg.group_advantage_weights) - set(groups)
        if unknown:
            raise ValueError(
                f"group_advantage_weights names {sorted(unknown)}, not in reward groups {groups}"
            )
        self.cfg = cfg
        self.reward_groups = groups
        self.split = num_value_heads == len(groups)
        if not self.split and cfg.group_advantage_weights:
            raise ValueError(
                "group_advantage_weights needs the split critic (one value head per group); "
                "the aggregate critic has one advantage of the summed reward"
            )
        self.group_weights = torch.tensor(
            [float(cfg.group_advantage_weights.get(g, 1.0)) for g in groups]
        )
        self.actor = actor
        self.critic = critic
        loss_critic = critic if critic_head is None else critic_head
        # inputs the loss may take from the batch; actor outputs (encoder latents) it may not,
        # so a critic head reads them fresh from the actor's forward, never stale copies
        produced = set(actor.out_keys)
        self._loss_in_keys = list(
            dict.fromkeys([*actor.in_keys, *(k for k in loss_critic.in_keys if k not in produced)])
        )
        # l2 per head, summed over heads: TorchRL averages the [B, V] loss over all elements,
        # so critic_coeff = coeff * V makes every head's loss a full single-critic loss.
        self.loss = ClipPPOLoss(
            actor,
            loss_critic,
            clip_epsilon=cfg.clip_epsilon,
            entropy_bonus=cfg.entropy_coeff > 0,
            entropy_coeff=cfg.entropy_coeff,
            critic_coeff=cfg.value_loss_coeff * num_value_heads,
            loss_critic_type="l2",
            clip_value=cfg.clip_value_loss,
            normalize_advantage=False,
            functional=False,
        )
        self.loss.set_keys(value=VALUE_KEY)
        self.params = [p for p in self.loss.parameters() if p.requires_grad]
        self.optimizer = torch.optim.Adam(self.params, lr=cfg.lr)
        self.lr = cfg.lr
        self.generator = generator if generator is not None else torch.Generator()
        self._warned_stale = False
        self._nonfinite_streak = 0  # consecutive steps skipped for a non-finite gradient

    @property
    def log_prob_key(self):
        """Key of the behaviour log-probability the collector must store."""
        return self.loss.tensor_keys.sample_log_prob

    def compute_advantage(
        self, batch: TensorDictBase, final_obs: TensorDictBase | None = None
    ) -> dict[str, float]:
        """Write ``"state_value"``, ``"advantage"`` ``[N, T, 1]`` and ``"value_target"``.

        ``batch`` is the ``[N, T]`` rollout as the collector stored it (``input_transform``
        normalises each chunk), with its ``"next"`` observations; or, with ``final_obs`` (the
        ``[N]`` root observations after the rollout), without them (a compact rollout): a
        step's next observation is then the next step's root one, the last step's is
        ``final_obs``, and done steps bootstrap from V(s_t) as under native auto-reset.
        Returns the explained variance of the values w.r.t. the targets (mean over heads).
        """
        if batch.batch_dims != 2:
            raise ValueError(f"batch must be [N, T], got batch_size {tuple(batch.batch_size)}")
        n, t = batch.batch_size
        chunk = max(1, (n * t) // (self.cfg.num_minibatches * self.cfg.micro_batches))
        reward = batch.get(("next", "reward"))
        if reward.shape[-1] != len(self.reward_groups) or reward.dim() != 3:
            raise ValueError(
                f"('next','reward') has shape {tuple(reward.shape)}; expected [N, T, G] with "
                f"G = {len(self.reward_groups)} groups {self.reward_groups}"
            )
        transform = self.input_transform

        def next_transform(td: TensorDictBase) -> TensorDictBase:
            return transform(_zero_nan(td))  # auto-reset NaN rows (bootstrapped from value)

        value = _values(self.critic, batch.reshape(-1), chunk, transform).reshape(n, t, -1)
        if final_obs is None:
            next_td = batch.get("next")
            next_valid = _finite_rows(next_td, self.critic.in_keys, 2)  # [N, T]
            next_value = _values(self.critic, next_td.reshape(-1), chunk, next_transform)
            next_value = next_value.reshape(n, t, -1)
        else:
            if final_obs.batch_size != torch.Size([n]):
                raise ValueError(
                    f"final_obs has batch_size {tuple(final_obs.batch_size)}, expected [{n}]"
                )
            final = _values(self.critic, final_obs, chunk, next_transform).reshape(n, 1, -1)
            next_value = torch.cat((value[:, 1:], final), dim=1)
            next_valid = ~batch.get(("next", "done")).reshape(n, t)
        next_value = bootstrap_next_value(next_value, value, next_valid)
        if not self.split:
            reward = reward.sum(-1, keepdim=True)  # [N, T, 1] aggregate return
        advantage, value_target = grouped_gae(
            reward,
            value,
            next_value,
            batch.get(("next", "terminated")),
            batch.get(("next", "done")),
            self.cfg.gamma,
            self.cfg.lmbda,
        )
        # a sample with a non-finite input, action, log-prob, reward, value or advantage (a NaN
        # that reached the rollout, and the GAE steps before it) is dropped from the update
        inputs = [*self._loss_in_keys, self.loss.tensor_keys.action, self.log_prob_key]
        valid = _finite_rows(batch, inputs, 2)
        valid &= torch.isfinite(reward).all(-1) & torch.isfinite(advantage).all(-1)
        valid &= torch.isfinite(value).all(-1) & torch.isfinite(value_target).all(-1)
        weights = self.group_weights.to(advantage.device) if self.split else None
        advantage = torch.nan_to_num(advantage, nan=0.0, posinf=0.0, neginf=0.0)
        batch.set(VALUE_KEY, torch.nan_to_num(value, nan=0.0, posinf=0.0, neginf=0.0))
        batch.set("advantage", normalize_and_combine(advantage, weights, valid=valid))
        batch.set("value_target", torch.nan_to_num(value_target, nan=0.0, posinf=0.0, neginf=0.0))
        batch.set(VALID_KEY, valid)
        keep = valid.reshape(-1)
        flat_target = value_target.reshape(-1, value.shape[-1])[keep]
        resid = (flat_target - value.reshape(-1, value.shape[-1])[keep]).var(0, correction=0)
        ev = 1.0 - resid / flat_target.var(0, correction=0).clamp_min(1e-8)
        dropped = keep.numel() - int(keep.sum())
        return {"ppo/explained_variance": ev.mean().item(), "ppo/dropped_samples": dropped}

    def set_lr(self, lr: float) -> None:
        """The learning rate of every parameter group, clamped to ``[lr_min, lr_max]``."""
        self.lr = min(self.cfg.lr_max, max(self.cfg.lr_min, float(lr)))
        for group in self.optimizer.param_groups:
            group["lr"] = self.lr

    def _adapt_lr(self, kl: float) -> None:
        cfg = self.cfg
        if kl > 2.0 * cfg.desired_kl:
            self.set_lr(self.lr / cfg.lr_factor)
        elif 0.0 < kl < 0.5 * cfg.desired_kl:
            self.set_lr(self.lr * cfg.lr_factor)

    def _accumulate_gradients(
        self, flat: TensorDictBase, index: torch.Tensor, names: tuple[str, ...]
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Backward of the loss of the minibatch ``flat[index]``, in ``cfg.micro_batches``
        chunks whose losses are weighted by their share of it (the gradient of the whole
        minibatch's mean loss). Returns the minibatch means of ``names`` and of the k3 KL
        term ``[len(names) + 1]``, and of the importance ratio ``[]`` (all detached)."""
        size = index.numel()
        means = torch.zeros(len(names) + 1, device=flat.device)
        mean_ratio = torch.zeros((), device=flat.device)
        zero = torch.zeros((), device=flat.device)  # for metrics the loss does not report
        for chunk in index.tensor_split(self.cfg.micro_batches):
            share = chunk.numel() / size
            out = self.loss(self.input_transform(flat[chunk]))
            total = out["loss_objective"] + out["loss_critic"]
            if "loss_entropy" in out.keys():
                total = total + out["loss_entropy"]
            (total * share).backward()
            kl = out["mean_ratio"] - 1.0 + out["kl_approx"]
            values = [out.get(k, zero).detach() for k in names] + [kl.detach()]
            means += share * torch.stack(values)
            mean_ratio += share * out["mean_ratio"].detach()
        return means, mean_ratio

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """Epochs x minibatches of clipped PPO on ``batch`` (after :meth:`compute_advantage`).

        Gradients and the KL that drives the learning rate are averaged over ranks.
        """
        keys = [*self._loss_in_keys, VALUE_KEY, "advantage", "value_target"]
        keys += [self.loss.tensor_keys.action, self.log_prob_key]
        flat = batch.select(*dict.fromkeys(keys)).reshape(-1)
        valid = batch.get(VALID_KEY, None)
        if valid is not None and not bool(valid.all()):
            flat = flat[valid.reshape(-1)]
            if flat.numel() == 0:
                raise RuntimeError(
                    "every sample of the batch holds a non-finite value (observation, action, "
                    "reward or value): the policy or the env has diverged; resume from an "
                    "earlier checkpoint, or lower ppo.lr"
                )
        m = flat.numel()
        size = m // self.cfg.num_minibatches
        if size < 1:
            raise ValueError(
                f"batch of {m} samples cannot fill {self.cfg.num_minibatches} minibatches"
            )
        if size < self.cfg.micro_batches:
            raise ValueError(
                f"minibatches of {size} samples cannot be split into "
                f"ppo.micro_batches={self.cfg.micro_batches} chunks"
            )
        names = ("clip_fraction", "entropy", "loss_objective", "loss_critic")
        sums = torch.zeros(len(names) + 2, device=flat.device)  # ..., grad_norm, approx_kl
        count = skipped = 0
        ratio_error = 0.0
        for epoch in range(self.cfg.num_epochs):
            perm = torch.randperm(m, generator=self.generator).to(flat.device)
            for i in range(self.cfg.num_minibatches):
                self.optimizer.zero_grad(set_to_none=True)
                step, mean_ratio = self._accumulate_gradients(
                    flat, perm[i * size : (i + 1) * size], names
                )
                # k3 estimator of KL(old || new): mean(r - 1 - log r) = mean_ratio - 1 + kl_approx
                kl = all_reduce_mean(step[-1])
                all_reduce_gradients(self.params)
                grad_norm = torch.nn.utils.clip_grad_norm_(self.params, self.cfg.max_grad_norm)
                # one host read per minibatch; the all-reduced gradient norm is the same on
                # every rank, so every rank skips the same steps
                kl_value, norm_value, ratio = torch.stack(
                    [kl.detach(), grad_norm.detach(), mean_ratio]
                ).tolist()
                if epoch == 0 and i == 0:  # no step taken yet: the ratio is 1 unless stale
                    ratio_error = abs(ratio - 1.0)
                if not math.isfinite(norm_value):  # a non-finite loss or gradient: no step
                    self.optimizer.zero_grad(set_to_none=True)
                    skipped += 1
                    self._nonfinite_streak += 1
                    if self._nonfinite_streak >= self.cfg.max_nonfinite_steps:
                        raise RuntimeError(
                            f"{self._nonfinite_streak} PPO steps in a row had a non-finite loss "
                            f"or gradient (ppo.max_nonfinite_steps={self.cfg.max_nonfinite_steps})"
                            ": training has diverged; resume from an earlier checkpoint or lower "
                            "ppo.lr"
                        )
                    continue
                self._nonfinite_streak = 0
                if self.cfg.adaptive_lr and math.isfinite(kl_value):
                    self._adapt_lr(kl_value)
                self.optimizer.step()
                sums += torch.cat([step[:-1], grad_norm.detach().reshape(1), kl.reshape(1)])
                count += 1
        mean = (sums / count).tolist() if count else [math.nan] * sums.numel()
        metrics = {
            "ppo/clip_fraction": mean[0],
            "ppo/entropy": mean[1],
            "ppo/surrogate_loss": mean[2],
            "ppo/value_loss": mean[3],
            "ppo/grad_norm": mean[4],
            "ppo/approx_kl": mean[5],
            "ppo/lr": self.lr,
            "ppo/initial_ratio_error": ratio_error,
            "ppo/skipped_steps": skipped,
        }
        if ratio_error > 1e-3 and not self._warned_stale:
            self._warned_stale = True
            warnings.warn(
                f"first minibatch importance ratio is off by {ratio_error:.2e} before any "
                "update: the collector acted with other weights or observations than the update "
                "sees (stale policy copy, or normaliser changed during collection)",
                stacklevel=2,
            )
        return metrics

    def state_dict(self) -> dict:
        """Optimiser state, learning rate and shuffling generator (model weights excluded)."""
        return {
            "optimizer": self.optimizer.state_dict(),
            "lr": self.lr,
            "generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.optimizer.load_state_dict(state["optimizer"])
        self.lr = float(state["lr"])
        for group in self.optimizer.param_groups:
            group["lr"] = self.lr
        self.generator.set_state(state["generator"].cpu())
