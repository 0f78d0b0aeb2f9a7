"""The PGMT tracking environment: reward/observation/termination terms and a TorchRL EnvBase.

Terms are small functions over a ``TrackingState`` (``rewards``, ``observations``,
``terminations``, ``relaxation``, ``randomization``); ``TrackingEnv`` wires them over
``pgmt.sim``, ``pgmt.motion`` and ``pgmt.terrain``.
"""

from pgmt.envs.config import (
    EnvConfig,
    PositionCorrectionConfig,
    RandomizationConfig,
    RecoveryConfig,
    RelaxationConfig,
    RewardConfig,
    RewardTermConfig,
    TerminationConfig,
)
from pgmt.envs.state import BodyLayout, TrackingState

__all__ = [
    "BodyLayout",
    "EnvConfig",
    "PositionCorrectionConfig",
    "RandomizationConfig",
    "RecoveryConfig",
    "RelaxationConfig",
    "RewardConfig",
    "RewardTermConfig",
    "TerminationConfig",
    "TrackingEnv",
    "TrackingState",
]


def __getattr__(name: str):
    # the EnvBase pulls in torchrl and the simulator: import it on first use only
    if name == "TrackingEnv":
        from pgmt.envs.tracking_env import TrackingEnv

        return TrackingEnv
    raise AttributeError(f"module 'pgmt.envs' has no attribute {name!r}")
