"""Configuration of PPO and of the training loop (anchor defaults: BeyondMimic/mjlab G1)."""

from __future__ import annotations

from dataclasses import dataclass, field

LOGGERS = ("jsonl", "wandb", "tensorboard")
"""What ``TrainerConfig.loggers`` may name."""


@dataclass
class PPOConfig:
    """PPO with per-group GAE, clipped surrogate and an adaptive learning rate."""

    gamma: float = 0.99
    """Discount per control step (dimensionless)."""
    lmbda: float = 0.95
    """GAE lambda (dimensionless)."""
    clip_epsilon: float = 0.2
    """Ratio clip of the surrogate objective; also the clip of the value update."""
    clip_value_loss: bool = True
    """Clip the value prediction to old value +- clip_epsilon and take the pessimistic loss."""
    entropy_coeff: float = 0.005
    """Weight of the entropy bonus (per sample, entropy summed over action dims)."""
    value_loss_coeff: float = 1.0
    """Weight of each value head's squared-error loss (heads are summed, not averaged)."""
    group_advantage_weights: dict[str, float] = field(default_factory=dict)
    """Split critic only: weight of each group's normalised advantage in the sum (default 1.0)."""
    num_epochs: int = 5
    """Passes over each collected batch."""
    num_minibatches: int = 4
    """Minibatches per epoch (the N*T batch is shuffled and split evenly)."""
    micro_batches: int = 1
    """Chunks each minibatch's forward/backward is split into, gradients accumulated (and the
    critic's chunks for GAE as small): the same update, to float rounding, with ~1/k of the
    activation memory, for large env counts."""
    lr: float = 1e-3
    """Initial Adam learning rate (of a fresh run; see ``warm_start_lr``)."""
    warm_start_lr: bool = True
    """A stage started from another stage's checkpoint (stage 2 from stage 1) starts at that
    checkpoint's learning rate, where its adaptive schedule had settled, not at ``lr``: a
    fresh 1e-3 moves a converged policy far in one update (`benchmarks/RESULTS.md`)."""
    adaptive_lr: bool = True
    """Adapt the learning rate to hold the approximate KL near desired_kl (rsl_rl schedule)."""
    desired_kl: float = 0.01
    """Target KL(old || new) per minibatch (nats) of the adaptive schedule."""
    lr_factor: float = 1.5
    """Adaptive schedule: divide lr by this above 2*desired_kl, multiply below desired_kl/2."""
    lr_min: float = 1e-5
    """Lower bound of the adaptive learning rate."""
    lr_max: float = 1e-2
    """Upper bound of the adaptive learning rate."""
    max_grad_norm: float = 1.0
    """Global gradient-norm clip (L2 over all parameters)."""
    max_nonfinite_steps: int = 20
    """A minibatch step whose loss or gradient is non-finite is skipped (counted as
    ``ppo/skipped_steps``); this many in a row stop training with an error."""

    def __post_init__(self) -> None:
        if not (0.0 < self.gamma <= 1.0 and 0.0 <= self.lmbda <= 1.0):
            raise ValueError(
                f"gamma={self.gamma}, lmbda={self.lmbda}: need 0<gamma<=1, 0<=lmbda<=1"
            )
        for name in ("num_epochs", "num_minibatches", "micro_batches", "max_nonfinite_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)} must be >= 1")
        if not (0.0 < self.lr_min <= self.lr <= self.lr_max):
            raise ValueError(
                f"need lr_min <= lr <= lr_max, got {self.lr_min}, {self.lr}, {self.lr_max}"
            )
        if self.lr_factor <= 1.0:
            raise ValueError(f"lr_factor={self.lr_factor} must be > 1")


@dataclass
class TrainerConfig:
    """The iteration loop: collection size, run length, checkpoints and logging."""

    steps_per_env: int = 24
    """Control steps collected per env per iteration (T); frames_per_batch = N * T."""
    max_iterations: int = 30000
    """Stop after this many PPO iterations (counted over resumes)."""
    seed: int = 0
    """Base seed; rank r of a distributed run uses seed + r."""
    stage: str = "pretrain"
    """Training stage name stored in checkpoints (a checkpoint of another stage is refused)."""
    time_budget_s: float | None = None
    """Stop (with a checkpoint) once this much wall-clock time has passed in ``train`` (s)."""
    compact_rollout: bool = True
    """Store each step's observations once (TorchRL's ``compact_obs``): a step's next
    observation is the next step's root one and the last step's comes from the collector, which
    halves the rollout's memory. Needs an env with native auto-reset (NaN next observations at
    done steps)."""
    normalize_observations: bool = True
    """Normalise observations with running mean/variance (saved in checkpoints)."""
    normalize_keys: list[str] | None = None
    """Keys to normalise, dot-joined ("obs.proprio"); None = every float leaf under "obs"."""
    normalizer_std_floor: float = 0.05
    """Smallest spread an observation feature is divided by (its own units: rad, rad/s, m):
    a feature the training motions never moved cannot turn an unseen value into 80 sigmas."""
    normalizer_clip: float = 10.0
    """Bound on every normalised observation value (sigmas)."""
    save_every: int = 500
    """Save a checkpoint every this many iterations (and at the end and on SIGINT/SIGTERM)."""
    plot_every: int = 100
    """Redraw the learning-curve PNG every this many iterations (and at the end)."""
    loggers: list[str] = field(default_factory=lambda: ["jsonl", "wandb"])
    """Where each iteration's record goes: ``jsonl`` (``metrics.jsonl``, the canonical record,
    always written), ``wandb`` (Weights & Biases, offline unless ``WANDB_MODE=online``),
    ``tensorboard`` (event files under ``tensorboard/`` in the run folder); TorchRL's loggers
    (`pgmt.rl.logger`), x-axis env steps."""
    wandb_project: str = "pgmt"
    """W&B project name."""
    wandb_entity: str | None = None
    """W&B entity (team or user; None: the account's default)."""
    wandb_tags: list[str] = field(default_factory=list)
    """W&B tags of the run."""
    wandb_group: str | None = None
    """W&B group of the run's chunks (None: the run folder's name and a random suffix, kept in
    the checkpoint so that every chunk of the run shares it)."""
    progress_bar: bool = True
    """Show a tqdm progress bar (rank 0 only)."""
    compile_model: bool = False
    """``torch.compile`` the policy's parts (`PGMTPolicy.compile_parts`) for acting and the
    update; the first iterations pay the compile."""
    release_cache: bool = False
    """CUDA: hand torch's cached free blocks back to the card (``torch.cuda.empty_cache``)
    after each collection, so that the update's peak is not stacked on the blocks the rollout
    freed; it costs re-mapping them every iteration (`bench memory --release-cache`)."""

    def __post_init__(self) -> None:
        for name in ("steps_per_env", "max_iterations", "save_every", "plot_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)} must be >= 1")
        if self.time_budget_s is not None and self.time_budget_s <= 0:
            raise ValueError(f"time_budget_s={self.time_budget_s} must be > 0 (or None: no budget)")
        unknown = sorted(set(self.loggers) - set(LOGGERS))
        if unknown or "jsonl" not in self.loggers:
            raise ValueError(
                f"trainer.loggers={list(self.loggers)}: use names of {list(LOGGERS)}, with jsonl "
                "(metrics.jsonl is the record every tool here reads), e.g. [jsonl,tensorboard]"
            )
