"""PPO on TorchRL with per-group GAE, the training loop, checkpoints, logging and DDP."""

from pgmt.rl.checkpoint import architecture_signature, load_checkpoint, save_checkpoint
from pgmt.rl.config import PPOConfig, TrainerConfig
from pgmt.rl.distributed import DistInfo, distributed_session, init_distributed
from pgmt.rl.gae import bootstrap_next_value, grouped_gae, normalize_and_combine
from pgmt.rl.logger import FIXED_METRICS, MetricsLogger, plot_learning_curves, read_metrics
from pgmt.rl.normalizer import NormalizedModule, ObservationNormalizer
from pgmt.rl.ppo import PPOUpdate
from pgmt.rl.rundir import write_run_info
from pgmt.rl.trainer import Trainer, checkpoint_path, latest_checkpoint

__all__ = [
    "FIXED_METRICS",
    "DistInfo",
    "MetricsLogger",
    "NormalizedModule",
    "ObservationNormalizer",
    "PPOConfig",
    "PPOUpdate",
    "Trainer",
    "TrainerConfig",
    "architecture_signature",
    "bootstrap_next_value",
    "checkpoint_path",
    "distributed_session",
    "grouped_gae",
    "init_distributed",
    "latest_checkpoint",
    "load_checkpoint",
    "normalize_and_combine",
    "plot_learning_curves",
    "read_metrics",
    "save_checkpoint",
    "write_run_info",
]
