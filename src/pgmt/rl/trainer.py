"""The PPO training loop: collect, per-group GAE, update, log, checkpoint.

The trainer takes any env, actor and critic that follow docs/interfaces.md: a TorchRL env
with batch ``[N]``, ``reward_groups``, ``("next", "reward") [N, G]`` and native auto-reset;
a probabilistic actor that stores its action log-prob; a critic writing ``"state_value"``
``[.., G]`` (split) or ``[.., 1]`` (aggregate). Optional env hooks:

- ``episode_stats() -> dict[str, float]``: called once per iteration, logged verbatim (e.g.
  ``curriculum/terrain_level_mean``); its names override the trainer's own ``episode/*``.
- ``state_dict()`` / ``load_state_dict(state)``: extra env state (curriculum, sampler) kept in
  checkpoints, one per rank.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.collectors import Collector
from torchrl.envs import EnvBase
from tqdm.auto import tqdm

from pgmt.rl.checkpoint import (
    architecture_signature,
    load_checkpoint,
    refuse_weights_only,
    rng_state,
    save_checkpoint,
    set_rng_state,
)
from pgmt.rl.config import PPOConfig, TrainerConfig
from pgmt.rl.distributed import (
    broadcast_module,
    get_dist_info,
    is_distributed,
    rank_spread,
)
from pgmt.rl.episodes import EpisodeTracker, combine_rank_stats
from pgmt.rl.logger import MetricsLogger
from pgmt.rl.normalizer import NormalizedModule, ObservationNormalizer
from pgmt.rl.phases import PhaseClock
from pgmt.rl.ppo import VALUE_KEY, PPOUpdate
from pgmt.rl.progress import TrainingProgress

log = logging.getLogger(__name__)

CHECKPOINT_DIR = "checkpoints"


def checkpoint_path(run_dir: str | Path, iteration: int) -> Path:
    """Where the checkpoint of ``iteration`` lives in a run folder."""
    return Path(run_dir) / CHECKPOINT_DIR / f"iter_{iteration:07d}.pt"


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The checkpoint with the highest iteration in ``run_dir`` (None if there is none)."""
    files = sorted((Path(run_dir) / CHECKPOINT_DIR).glob("iter_*.pt"))
    return files[-1] if files else None


def _to_cpu(obj: Any) -> Any:
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if isinstance(obj, Mapping):
        return {k: _to_cpu(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(_to_cpu(v) for v in obj)
    return obj


def _env_state(env: EnvBase) -> dict | None:
    """``env.state_dict()`` when the env defines its own (not nn.Module's buffer dump)."""
    if type(env).state_dict is nn.Module.state_dict:
        return None
    return env.state_dict()


def _observation_shapes(env: EnvBase, keys: list[str] | None) -> dict:
    """``{key: per-sample shape}`` of the float observations to normalise."""
    spec = env.observation_spec
    batch_dims = len(env.batch_size)
    if keys is None:
        chosen = [
            k
            for k in spec.keys(True, True)
            if isinstance(k, tuple) and k[0] == "obs" and spec[k].dtype.is_floating_point
        ]
        if not chosen:
            raise ValueError(
                'normalize_keys=None found no float observation under "obs" in the env spec; '
                "list the keys to normalise or set normalize_observations=False"
            )
    else:
        chosen = [tuple(k.split(".")) if "." in k else k for k in keys]
        for k in chosen:
            if k not in spec.keys(True, True):
                raise ValueError(f"normalize_keys entry {k!r} is not an observation of the env")
    return {k: tuple(spec[k].shape[batch_dims:]) for k in chosen}


class Trainer:
    """PPO on one env per process; data-parallel under ``torchrun`` (see pgmt.rl.distributed).

    Args:
        env: the batched env of this rank (already on its device).
        actor: probabilistic actor (``return_log_prob=True``), on ``env.device``.
        critic: value module writing ``"state_value"``, on ``env.device``; it may share
            submodules with the actor.
        ppo_cfg: PPO hyper-parameters.
        cfg: loop settings (seed, stage, checkpoints, logging).
        run_dir: run folder (metrics, checkpoints, plots); only rank 0 writes.
        config: the resolved run config, stored in checkpoints and given to wandb.
        model: the module owning every actor and critic parameter (e.g. the policy object);
            its state dict is the checkpoint's ``"model"``. Default: ``ModuleDict(actor=...,
            critic=...)``.
        critic_head: the critic minus the encoder it shares with the actor (reads the
            actor's latent outputs): the PPO loss then runs the encoder once per minibatch
            (see :class:`~pgmt.rl.ppo.PPOUpdate`).
    """

    def __init__(
        self,
        env: EnvBase,
        actor: TensorDictModuleBase,
        critic: TensorDictModuleBase,
        ppo_cfg: PPOConfig,
        cfg: TrainerConfig,
        run_dir: str | Path,
        config: Mapping[str, Any] | None = None,
        model: nn.Module | None = None,
        critic_head: TensorDictModuleBase | None = None,
    ) -> None:
        if len(env.batch_size) != 1:
            raise ValueError(f"env batch_size {tuple(env.batch_size)}: expected [N]")
        groups = getattr(env, "reward_groups", None)
        if not groups:
            raise ValueError("env has no reward_groups: name the G reward groups of [N, G] rewards")
        if cfg.compact_rollout and not env.__dict__.get("_torchrl_native_autoreset", False):
            raise ValueError(
                "trainer.compact_rollout needs an env with native auto-reset (its done steps' "
                "next observations are NaN); set trainer.compact_rollout=false for this env"
            )
        self.env = env
        self.actor = actor
        self.critic = critic
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        self.config = dict(config or {})
        self.dist = get_dist_info()
        self.device = env.device
        self.seed = cfg.seed + self.dist.rank
        torch.manual_seed(self.seed)
        env.set_seed(self.seed)

        self.normalizer = None
        if cfg.normalize_observations:
            self.normalizer = ObservationNormalizer(
                _observation_shapes(env, cfg.normalize_keys),
                std_floor=cfg.normalizer_std_floor,
                clip=cfg.normalizer_clip,
            )
            self.normalizer.to(self.device)
        num_values = self._probe_value_heads()
        self.model = (
            model if model is not None else nn.ModuleDict({"actor": actor, "critic": critic})
        )
        owned = {id(p) for p in self.model.parameters()}
        if any(id(p) not in owned for m in (actor, critic) for p in m.parameters()):
            raise ValueError(
                "model does not own every actor/critic parameter: pass the module that holds "
                "them all (its state dict is what checkpoints save)"
            )
        broadcast_module(self.model)  # identical initial weights on every rank
        self.ppo = PPOUpdate(
            actor,
            critic,
            ppo_cfg,
            groups,
            num_values,
            generator=torch.Generator().manual_seed(self.seed),
            critic_head=critic_head,
            input_transform=None if self.normalizer is None else self.normalizer.normalize,
        )
        self.tracker = EpisodeTracker(env.batch_size[0], groups, self.device)
        self.iteration = 0
        self.env_steps = 0
        self.wall_s = 0.0
        self._clock_origin: float | None = None  # perf_counter() at wall_s = 0
        self._collector: Collector | None = None
        self._pending_rng: dict | None = None
        self._resumed = False
        self._mark_resume = False  # tag the first record after a resume (``run/resumed``)
        self._wandb_id: str | None = None
        self._wandb_group: str | None = None
        self._stop_requested = False
        self.logger: MetricsLogger | None = None

    # ------------------------------------------------------------------ setup
    def _probe_value_heads(self) -> int:
        td = self.env.observation_spec.zero()
        if self.normalizer is not None:
            td = self.normalizer.normalize(td)
        with torch.no_grad():
            value = self.critic(td.copy()).get(VALUE_KEY)
        if value.shape[:-1] != self.env.batch_size:
            raise ValueError(
                f"critic wrote state_value of shape {tuple(value.shape)}; expected "
                f"[N, G] or [N, 1] with N = {self.env.batch_size[0]}"
            )
        return value.shape[-1]

    @property
    def architecture(self) -> dict[str, list[int]]:
        """Names and shapes of all model (and normaliser) tensors, checked on resume."""
        arch = architecture_signature(self.model)
        if self.normalizer is not None:
            arch.update(
                {f"normalizer.{k}": v for k, v in architecture_signature(self.normalizer).items()}
            )
        return arch

    def policy(self) -> NormalizedModule:
        """The acting policy: observation normalisation, then the actor (for eval/export)."""
        return NormalizedModule(self.normalizer, self.actor)

    def _make_collector(self) -> None:
        n = self.env.batch_size[0]
        # No policy_device: the collector must act with the very modules PPO updates (with a
        # policy device set it deep-copies the policy when a device compares unequal).
        # the rollout keeps the action and its log-prob, not the actor's other outputs (encoder
        # latents, distribution parameters: a quarter of a stage-2 rollout); the update
        # recomputes them from the observations
        stored = [self.ppo.loss.tensor_keys.action, self.ppo.log_prob_key]
        self._collector = Collector(
            self.env,
            NormalizedModule(self.normalizer, self.actor, out_keys=stored),
            frames_per_batch=n * self.cfg.steps_per_env,
            total_frames=-1,
            env_device=self.device,
            storing_device=self.device,
            trust_policy=True,
            auto_register_policy_transforms=False,
            # the batch is used up before the next rollout: no copy of the collector's buffer
            # (and no side stream plus event wait around it)
            return_same_td=True,
            no_cuda_sync=True,
            compact_obs=self.cfg.compact_rollout,
        )
        self._collector_iter = iter(self._collector)
        if self._pending_rng is not None:  # after the collector's reset, as in the saved run
            set_rng_state(self._pending_rng)
            self._pending_rng = None

    # ------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume (collective: every rank must call it)."""
        rank_state = _to_cpu(
            {
                "rng": rng_state(),
                "env": _env_state(self.env),
                "episodes": self.tracker.state_dict(),
            }
        )
        ranks = [rank_state]
        if is_distributed():
            gathered: list = [None] * self.dist.world_size if self.dist.is_main else None
            dist.gather_object(rank_state, gathered, dst=0)
            ranks = gathered
        return {
            "stage": self.cfg.stage,
            "architecture": self.architecture,
            "model": self.model.state_dict(),
            "normalizer": None if self.normalizer is None else self.normalizer.state_dict(),
            "ppo": self.ppo.state_dict(),
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "wall_s": self.wall_s,
            "world_size": self.dist.world_size,
            "ranks": ranks,
            "config": self.config,
            "wandb_id": self.logger.wandb_id if self.logger is not None else self._wandb_id,
            "wandb_group": self.logger.wandb_group if self.logger is not None
            else self._wandb_group,
        }  # fmt: skip

    def save(self, path: str | Path | None = None) -> Path | None:
        """Write a checkpoint (rank 0; collective). Returns the path on rank 0."""
        state = self.state_dict()
        if not self.dist.is_main:
            return None
        saved = save_checkpoint(path or checkpoint_path(self.run_dir, self.iteration), state)
        if self.logger is not None:  # online: a new version of the run's model artifact
            self.logger.media.artifact(
                saved, f"{self.run_dir.name}-{self.cfg.stage}", "model",
                {"iteration": self.iteration, "env_steps": self.env_steps},
            )  # fmt: skip
        return saved

    def resume(self, path: str | Path) -> None:
        """Continue from a checkpoint of the same stage and architecture (before :meth:`train`)."""
        if self._collector is not None:
            raise RuntimeError("resume() must be called before train()")
        state = load_checkpoint(path, self.cfg.stage, self.architecture, map_location=self.device)
        refuse_weights_only(state, path, "resume from")
        self.model.load_state_dict(state["model"])
        if self.normalizer is not None:
            self.normalizer.load_state_dict(state["normalizer"])
        self.ppo.load_state_dict(state["ppo"])
        self.iteration = int(state["iteration"])
        self.env_steps = int(state["env_steps"])
        self.wall_s = float(state["wall_s"])
        self._wandb_id = state.get("wandb_id")
        self._wandb_group = state.get("wandb_group") or self._wandb_id  # older checkpoints
        ranks = state["ranks"]
        rank_state = ranks[self.dist.rank % len(ranks)]
        if rank_state["env"] is not None:
            self.env.load_state_dict(rank_state["env"])
        self.tracker.load_state_dict(_to_device(rank_state["episodes"], self.device))
        # RNG streams continue exactly only with the same world size; otherwise rank r keeps
        # its fresh seed + r stream.
        self._pending_rng = rank_state["rng"] if len(ranks) == self.dist.world_size else None
        self._resumed = True
        self._mark_resume = True

    def warm_start(
        self,
        path: str | Path,
        load_model: Callable[[nn.Module, dict[str, torch.Tensor]], None],
    ) -> dict[str, Any]:
        """Start a new stage from another stage's checkpoint (counters and optimiser moments
        fresh; the learning rate the checkpoint's, with ``ppo.warm_start_lr``).

        ``load_model(model, state)`` copies the checkpoint's model state into ``self.model``
        (e.g. stage-1 weights into a stage-2 model that adds a terrain encoder and a value
        head). Normaliser statistics of the observation keys both stages share are kept.
        Returns the checkpoint.
        """
        if self._collector is not None:
            raise RuntimeError("warm_start() must be called before train()")
        state = load_checkpoint(path, map_location=self.device)
        if self.ppo.cfg.warm_start_lr:  # its learning rate is in the optimiser state
            refuse_weights_only(state, path, "take the learning rate from (ppo.warm_start_lr)")
        load_model(self.model, state["model"])
        broadcast_module(self.model)
        if self.normalizer is not None and state.get("normalizer") is not None:
            self.normalizer.load_matching(state["normalizer"])
        lr = (state.get("ppo") or {}).get("lr")
        if self.ppo.cfg.warm_start_lr and lr is not None:
            self.ppo.set_lr(lr)
        return state

    # ------------------------------------------------------------------ loop
    def _env_stats(self) -> dict[str, float]:
        stats_fn = getattr(self.env, "episode_stats", None)
        if stats_fn is None:
            return {}
        stats = {k: float(v) for k, v in stats_fn().items()}
        if is_distributed() and stats:
            keys = sorted(stats)
            local = torch.tensor([stats[k] for k in keys], dtype=torch.float64, device=self.device)
            gathered = [torch.empty_like(local) for _ in range(self.dist.world_size)]
            dist.all_gather(gathered, local)
            stats = combine_rank_stats([dict(zip(keys, g.tolist(), strict=True)) for g in gathered])
        return stats

    def _final_obs(self) -> TensorDictBase | None:
        """Compact rollouts: the root observations after the last step (the collector's
        carrier: the first step of the next rollout)."""
        if not self.cfg.compact_rollout:
            return None
        carrier = getattr(self._collector, "_carrier", None)
        if carrier is None:
            raise RuntimeError(
                "trainer.compact_rollout needs the collector's carrier (TorchRL 0.14's "
                "Collector._carrier) and found none: set trainer.compact_rollout=false"
            )
        return carrier

    def iterate(self) -> dict[str, Any]:
        """One PPO iteration (collect, advantage, update, normaliser); returns its metrics."""
        if self._collector is None:
            self._make_collector()
        t0 = time.perf_counter()
        if self._clock_origin is None:
            self._clock_origin = t0 - self.wall_s
        # the model's own schedule (a terrain gate opening), set before the rollout acts
        schedule = getattr(self.model, "training_schedule", None)
        scheduled = schedule(self.iteration) if schedule is not None else {}
        phases = PhaseClock(self.device)
        data = next(self._collector_iter)
        log_prob_key = self.ppo.log_prob_key
        if log_prob_key not in data.keys(True, True):
            raise KeyError(
                f"the collected batch has no {log_prob_key!r}: build the actor with "
                "return_log_prob=True"
            )
        if self.cfg.release_cache and self.device.type == "cuda":
            torch.cuda.empty_cache()
        phases.mark("collect")
        metrics: dict[str, Any] = {**self.tracker.consume(data), **scheduled}
        # PPO normalises each chunk and minibatch itself (no normalised copy of the rollout);
        # the statistics move only after the update, as the collector acted with them
        batch = data.copy()
        metrics.update(self.ppo.compute_advantage(batch, final_obs=self._final_obs()))
        phases.mark("advantage")
        metrics.update(self.ppo.update(batch))
        phases.mark("update")
        if self.normalizer is not None:
            self.normalizer.update(data)
        metrics.update(self._env_stats())
        elapsed = time.perf_counter() - t0
        steps = data.numel() * self.dist.world_size
        self.iteration += 1
        self.env_steps += steps
        self.wall_s = time.perf_counter() - self._clock_origin
        peak = card = 0.0
        if self.device.type == "cuda":
            peak = torch.cuda.max_memory_allocated(self.device) / 2**30
            # the whole card: torch's cache, mujoco-warp's buffers, the CUDA context, others
            free, total = torch.cuda.mem_get_info(self.device)
            card = (total - free) / 2**30
        if is_distributed():
            metrics["dist/param_spread"], peak, card = self._rank_checks(peak, card)
        metrics.update(
            {
                "iteration": self.iteration,
                "env_steps": self.env_steps,
                "stage": self.cfg.stage,
                "perf/env_steps_per_s": steps / elapsed,
                "perf/s_per_iteration": elapsed,
                **{f"perf/{name}_s": sec for name, sec in phases.seconds().items()},
                "perf/peak_gpu_mem_gib": peak,
                "perf/card_mem_gib": card,
                "time/wall_s": self.wall_s,
            }
        )
        return metrics

    def _rank_checks(self, peak_gib: float, card_gib: float) -> tuple[float, float, float]:
        """Data-parallel health: ``(spread, peak, card)``, the largest difference between ranks
        of any parameter, buffer or normaliser statistic (0 while they stay identical), and the
        torch peak and card use (GiB) of the fullest rank. Collective."""
        replicated = [*self.model.parameters(), *self.model.buffers()]
        if self.normalizer is not None:
            replicated += list(self.normalizer.buffers())
        spread = rank_spread(replicated)
        if spread != 0.0:
            log.warning("iteration %d: parameters differ between ranks by up to %.3g (they "
                        "should stay identical)", self.iteration, spread)  # fmt: skip
        memory = torch.tensor([peak_gib, card_gib], device=self.device)
        dist.all_reduce(memory, op=dist.ReduceOp.MAX)
        return spread, float(memory[0]), float(memory[1])

    def _install_signal_handlers(self) -> dict:
        if threading.current_thread() is not threading.main_thread():
            return {}

        def handler(signum, frame):
            if self._stop_requested:  # second signal: stop now
                signal.signal(signum, signal.SIG_DFL)
                raise KeyboardInterrupt
            self._stop_requested = True
            tqdm.write(
                f"signal {signal.Signals(signum).name}: finishing iteration, saving, exiting "
                "(send again to abort without saving)"
            )

        previous = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)
        return previous

    def _stop_reason(self, started_s: float) -> str | None:
        """``"interrupted"`` (a signal), ``"budget"`` (``cfg.time_budget_s`` spent since the
        ``perf_counter`` time ``started_s``) or None, the same on every rank: one rank's stop
        stops all, since a rank that went on alone would wait forever in the next collective."""
        budget = self.cfg.time_budget_s
        spent = budget is not None and time.perf_counter() - started_s >= budget
        flags = torch.tensor([float(self._stop_requested), float(spent)], device=self.device)
        if is_distributed():
            dist.all_reduce(flags, op=dist.ReduceOp.MAX)
        interrupted, spent = flags.tolist()
        return "interrupted" if interrupted else "budget" if spent else None

    def _postfix(self, record: Mapping[str, Any]) -> dict[str, str]:
        groups = [
            f"{k.rsplit('/', 1)[-1]}:{v:.2f}"
            for k, v in record.items()
            if k.startswith("episode/return/") and v is not None
        ]
        length = record.get("episode/length_mean")
        return {
            "ret": " ".join(groups),
            "len": "-" if length is None else f"{length:.0f}",
            "sps": f"{record['perf/env_steps_per_s']:.0f}",
        }

    def train(self, num_iterations: int | None = None) -> str:
        """Run until ``max_iterations`` (or ``num_iterations`` more); returns why it stopped.

        Returns ``"done"``, ``"budget"`` (``cfg.time_budget_s`` spent) or ``"interrupted"``
        (SIGINT/SIGTERM); in every case the current iteration is finished and a checkpoint saved,
        which every rank can read once this returns.
        """
        stop_at = self.cfg.max_iterations
        if num_iterations is not None:
            stop_at = min(stop_at, self.iteration + num_iterations)
        if self._collector is None:
            self._make_collector()
        if self.dist.is_main:
            self.logger = MetricsLogger(
                self.run_dir,
                loggers=self.cfg.loggers,
                project=self.cfg.wandb_project,
                entity=self.cfg.wandb_entity,
                tags=self.cfg.wandb_tags,
                config=self.config,
                wandb_id=self._wandb_id,
                wandb_group=self.cfg.wandb_group or self._wandb_group,
                resume_iteration=self.iteration if self._resumed else None,
            )
        previous = self._install_signal_handlers()
        bar = TrainingProgress(
            stage=self.cfg.stage, iteration=self.iteration, stop_at=stop_at,
            budget_s=self.cfg.time_budget_s,
            enabled=self.cfg.progress_bar and self.dist.is_main,
        )  # fmt: skip
        reason = "done"
        saved_at = None
        started = time.perf_counter()
        try:
            while self.iteration < stop_at:
                record = self.iterate()
                if self._mark_resume:
                    # every env started a fresh episode, so this iteration's episode statistics
                    # count only the (short) episodes that ended within it; curves mark it
                    record["run/resumed"] = 1
                    self._mark_resume = False
                if self.logger is not None:
                    self.logger.log(record)
                bar.update(self.iteration, self._postfix(record))
                if self.iteration % self.cfg.save_every == 0:
                    self.save()
                    saved_at = self.iteration
                if self.logger is not None and self.iteration % self.cfg.plot_every == 0:
                    self.logger.plot()
                stop = self._stop_reason(started)
                if stop is not None:
                    reason = stop
                    break
            if saved_at != self.iteration:
                self.save()
            if is_distributed():  # the last checkpoint is on disk before any rank goes on
                dist.barrier()
            if self.logger is not None:
                self.logger.plot()
        finally:
            bar.close()
            for sig, old in previous.items():
                signal.signal(sig, old)
            if self.logger is not None:
                self._wandb_id = self.logger.wandb_id
                self._wandb_group = self.logger.wandb_group
                self.logger.close()
                self.logger = None
        return reason

    def close(self) -> None:
        """Shut the collector down (the env stays open; its owner closes it)."""
        if self._collector is not None:
            self._collector.shutdown(close_env=False)
            self._collector = None


def _to_device(obj: Any, device: torch.device) -> Any:
    if isinstance(obj, torch.Tensor):
        return obj.to(device)
    if isinstance(obj, Mapping):
        return {k: _to_device(v, device) for k, v in obj.items()}
    return obj
