"""Configuration dataclasses of the tracking environment (one docstring line per field, with unit).

Defaults follow the PGMT reward table (weights, groups) and, where the paper is silent, the
BeyondMimic / mjlab G1 tracking task (kernel widths, termination thresholds); every such choice
is named in the docstring of the term that reads it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from pgmt import robot
from pgmt.envs.placement import PlacementConfig
from pgmt.obs_layout import HISTORY_LEN, NUM_FUTURE
from pgmt.reward_groups import REWARD_GROUPS, STAGES


@dataclass
class RewardTermConfig:
    """One reward term: its weight, its group and the keyword parameters of its function."""

    weight: float
    """Multiplier of the term's value (the paper's table); 0 disables the term (not computed)."""
    group: str
    """Reward group (critic head): ``upper``, ``lower``, ``terrain`` or ``aux``."""
    params: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the term function (kernel widths, thresholds; units in its docstring)."""


def _t(weight: float, group: str, **params: Any) -> RewardTermConfig:
    return RewardTermConfig(weight=weight, group=group, params=dict(params))


def default_reward_terms() -> dict[str, RewardTermConfig]:
    """The paper's reward table: name -> (weight, group, params)."""
    return {
        # upper body (both stages)
        "upper_link_pos": _t(1.0, "upper", std=0.3),
        "upper_link_ori": _t(1.0, "upper", std=0.4),
        "upper_link_lin_vel": _t(0.5, "upper", std=1.0),
        "upper_link_ang_vel": _t(0.5, "upper", std=3.14),
        "upper_joint_pos": _t(1.0, "upper", std=0.5),
        "upper_joint_vel": _t(0.5, "upper", std=5.0),
        # lower body (TA = terrain-aware relaxation applies)
        "lower_ta_link_pos": _t(0.5, "lower", std=0.3),
        "lower_ta_link_ori": _t(2.0, "lower", std=0.4),
        "lower_link_lin_vel": _t(0.5, "lower", std=1.0),
        "lower_link_ang_vel": _t(0.5, "lower", std=3.14),
        "lower_ta_joint_pos": _t(0.5, "lower", std=0.5),
        "lower_joint_vel": _t(0.5, "lower", std=5.0),
        # auxiliary
        "root_ori": _t(0.5, "aux", std=0.4),
        "corrected_root_vel": _t(2.0, "aux", std=0.5),
        "floating_anchor_pos": _t(1.0, "aux", std=0.3),
        "recovery_upward_vel": _t(12.5, "aux", max_speed=1.0, height_margin=0.1),
        "pelvis_vertical_acc": _t(-1e-3, "aux"),
        "ee_acc_mismatch": _t(-1e-3, "aux"),
        "action_rate": _t(-0.05, "aux"),
        "joint_limit": _t(-15.0, "aux"),
        "undesired_contact": _t(-0.1, "aux", threshold=1.0),
        "head_torso_impact": _t(-1e-5, "aux", threshold=0.0),
        # terrain contact (stage 2 only)
        "touchdown_quality": _t(10.0, "terrain", std=0.05),
        "ref_contact_match": _t(1.5, "terrain"),
        "slip": _t(-1.0, "terrain"),
        "stumble": _t(-20.0, "terrain", ratio=2.0),
        "contact_switching": _t(-30.0, "terrain", min_phase_s=0.1),
        "contact_force": _t(-1e-6, "terrain", max_force=400.0),
    }


@dataclass
class RewardConfig:
    """All reward terms and how they are combined."""

    terms: dict[str, RewardTermConfig] = field(default_factory=default_reward_terms)
    """Term name -> weight/group/params; names are those of ``pgmt.envs.rewards.REWARD_TERMS``."""
    scale_by_dt: bool = True
    """Multiply every weighted term by the control step (s), the mjlab/BeyondMimic convention."""
    contact_force_threshold: float = 5.0
    """Foot contact when the contact force norm exceeds this (N)."""
    touchdown_probe_half_extent: tuple[float, float] = (0.10, 0.04)
    """Half length, half width (m) of the foot patch whose height spread rates a touchdown."""


@dataclass
class RelaxationConfig:
    """Terrain-aware relaxation ê = max(0, e − α·χ(family)·τ(level)) on the lower-body TA terms."""

    families: tuple[str, ...] = ("slopes", "stairs", "boxes")
    """Terrain families where χ = 1 (elsewhere 0)."""
    tau_per_level: dict[str, float] = field(
        default_factory=lambda: {"link_pos": 0.01, "link_ori": 0.03, "joint_pos": 0.03}
    )
    """Slope of τ(level) per objective (m per level for link_pos, rad per level otherwise)."""
    tau_max: dict[str, float] = field(
        default_factory=lambda: {"link_pos": 0.08, "link_ori": 0.25, "joint_pos": 0.25}
    )
    """Saturation of τ(level) per objective (m or rad)."""
    alpha: dict[str, float | tuple[float, ...]] = field(
        default_factory=lambda: {"link_pos": 1.0, "link_ori": 1.0, "joint_pos": 1.0}
    )
    """α per objective: a scalar for every element or one value per lower-body link/joint (≥ 0)."""


@dataclass
class PositionCorrectionConfig:
    """Global position correction ṽ = v + clip(g(‖v‖)·λ_pos·e_xy, ±v̄)."""

    lambda_pos: float = 1.0
    """Gain λ_pos (1/s); 0 recovers pure velocity tracking."""
    max_correction: float = 0.5
    """Component-wise clip v̄ of the correction (m/s)."""
    gate_speed: float = 0.3
    """Speed scale v₀ of the gate g(s) = tanh(s / v₀) (m/s): 0 at rest, → 1 when moving."""


@dataclass
class TerminationConfig:
    """Tracking-failure thresholds, their terrain-level delays, and the horizon."""

    anchor_height: float = 0.25
    """Terminate when |terrain-relative anchor height − reference height| exceeds this (m)."""
    anchor_ori: float = 0.8
    """Terminate when the z components of gravity in the anchor frame differ by more than this."""
    ee_height: float = 0.25
    """Terminate when an end effector's terrain-relative height error exceeds this (m)."""
    delay_base_steps: int = 0
    """A failure must persist more than this many control steps at level 0 before terminating."""
    delay_per_level_steps: float = 1.0
    """Extra persistence (control steps) per terrain level (stage 2 only; 0 in stage 1)."""
    delay_max_steps: int = 10
    """Saturation of the persistence delay (control steps)."""
    horizon_s: float = 10.0
    """Episode time-out (s) -> truncation; the evaluation protocol uses 30 s."""
    end_of_clip: str = "truncate"
    """At the clip's last frame: ``truncate`` the episode, or ``hold`` the last frame to the horizon."""
    recovery_grace_s: float = 4.0
    """Failure terminations are off this long (s) after a start from the recovery pool."""


@dataclass
class RandomizationConfig:
    """Per-episode domain randomisation; every draw derives from the episode seed."""

    enabled: bool = True
    """Master switch (False: nominal dynamics, no noise, no delay, no pushes)."""
    friction: tuple[float, float] = (0.3, 1.6)
    """Uniform range of the sliding friction coefficient of the ground contact (-)."""
    mass_scale: tuple[float, float] = (0.9, 1.1)
    """Uniform range of the per-link mass multiplier (-)."""
    com_offset: float = 0.02
    """Half range of the uniform torso/pelvis centre-of-mass offset per axis (m)."""
    com_bodies: tuple[str, ...] = ("pelvis", "torso_link")
    """Bodies whose centre of mass is perturbed."""
    push_interval_s: tuple[float, float] = (1.0, 3.0)
    """Uniform range of the time between pushes (s)."""
    push_vel_xy: float = 0.5
    """Half range of the uniform planar root velocity change of a push (m/s)."""
    push_vel_z: float = 0.2
    """Half range of the uniform vertical root velocity change of a push (m/s)."""
    action_delay_steps: tuple[int, int] = (0, 2)
    """Inclusive range of the per-episode actuator delay (control steps)."""
    obs_noise: dict[str, float] = field(
        default_factory=lambda: {
            "anchor_ori": 0.05,
            "ang_vel": 0.2,
            "joint_pos": 0.01,
            "joint_vel": 0.5,
        }
    )
    """Half range of uniform observation noise per part (6-D rotation units, rad/s, rad, rad/s)."""
    encoder_bias: float = 0.01
    """Half range of the per-episode constant joint encoder bias (rad)."""
    init_joint_pos: float = 0.05
    """Half range of the initial joint position perturbation (rad)."""
    init_root_pos_xy: float = 0.05
    """Half range of the initial planar root position perturbation (m)."""
    init_root_yaw: float = 0.1
    """Half range of the initial heading perturbation (rad)."""
    init_root_vel: float = 0.1
    """Half range of the initial root linear and angular velocity perturbation (m/s, rad/s)."""


@dataclass
class RecoveryConfig:
    """Recovery curriculum: starts from an offline pool of post-fall states."""

    enabled: bool = True
    """Use the pool (needs ``pool_path``); the fraction below schedules how often."""
    pool_path: str | None = None
    """npz file with ``qpos [P, 36]`` and ``qvel [P, 35]`` (``python -m pgmt.envs recovery-pool``)."""
    max_fraction: float = 0.2
    """Largest share of episodes started from the pool (-)."""
    survival_start: float = 0.2
    """Smoothed survival of finished episodes (1 without a tracking failure, else length /
    horizon) where the share starts to grow (-). Finished episodes over-represent short ones:
    the LAFAN1 runs sat at 0.34 (stage 1 after 90 GPU-minutes) and 0.25-0.39 (stage 2), so a
    start at 0.5 never opened the pool (`benchmarks/RESULTS.md`, session 22)."""
    survival_full: float = 0.6
    """Survival at which the share reaches ``max_fraction`` (-)."""
    ema: float = 0.05
    """Smoothing factor of the measured survival per finished-episode batch (-)."""


@dataclass
class EnvConfig:
    """The tracking environment."""

    stage: str = "pretrain"
    """``pretrain`` (flat, 3 groups, recovery + adaptive sampling) or ``inject`` (terrain)."""
    num_envs: int = 64
    """Number of parallel worlds N."""
    backend: str = "mujoco"
    """Simulator backend: ``mujoco`` or ``mjwarp``."""
    device: str = "cpu"
    """Torch device of the simulator and every env tensor."""
    decimation: int = robot.CONTROL_DECIMATION
    """Physics substeps per control step (the run's one source: the sim and the recovery pool
    take it from here)."""
    num_future: int = NUM_FUTURE
    """K future reference frames at offsets 2^k − 1 (k < K): 0, 1, 3, 7, 15 frames (0–0.3 s)."""
    history_len: int = HISTORY_LEN
    """Frames of proprioception history H_t."""
    action_clip: float = 25.0
    """Actions are clipped to ``[-action_clip, action_clip]`` (action units: PD target =
    default pose + action scale x action) before they reach the actuators, the observation and
    the rewards. Every joint's farthest limit lies within 21.7 units of the default pose (the
    wrists' pitch and yaw, scale 0.075 rad), so no reachable target is cut; a runaway output
    (1e6) is. A non-finite action is replaced by 0 and ends its world's episode."""
    seed: int = 0
    """Base seed of training episode seeds, samplers and curricula."""
    adaptive_sampling: bool = True
    """Sample clips/start frames by failure (``AdaptiveSampler``); else uniform."""
    cuda_graphs: bool = True
    """On CUDA, capture the step's observation/reward/reset work in CUDA graphs around the
    physics graph (the env's host overhead is otherwise ~1,000 kernel launches per step). No
    effect on the CPU. Checked against the eager step by ``tests/test_envs_gpu.py``."""
    compile: bool = False
    """``torch.compile`` (inductor, static shapes, inductor's CUDA graphs off) the step's
    rewards, terminations and observations, and on the mask path (``sync_free``, the CUDA
    default) the actuator delay, push draws, the record of finished episodes, and the start
    and finish of new episodes, fusing their hundreds of small ops. The generator draws and
    the simulator stay eager. On CUDA the compiled kernels run inside the env's own CUDA
    graphs (``cuda_graphs``). The first step compiles (~20-40 s on 2 CPU cores, less with a
    warm inductor cache); values agree with the eager step to float rounding (~1e-6), done
    flags exactly unless a value lies within rounding of a threshold. What it saves:
    ``python -m pgmt.bench env --compile`` (figures in ``benchmarks/RESULTS.md``). Checked
    against the eager step by ``tests/test_envs_compile.py``."""
    rewards: RewardConfig = field(default_factory=RewardConfig)
    relaxation: RelaxationConfig = field(default_factory=RelaxationConfig)
    position_correction: PositionCorrectionConfig = field(default_factory=PositionCorrectionConfig)
    terminations: TerminationConfig = field(default_factory=TerminationConfig)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)
    placement: PlacementConfig = field(default_factory=PlacementConfig)
    """Where a stage-2 episode's reference lies on its tile (`pgmt.envs.placement`)."""

    def __post_init__(self) -> None:
        if self.stage not in STAGES:
            raise ValueError(f"EnvConfig.stage={self.stage!r}; use one of {STAGES}")
        if self.num_future < 1:
            raise ValueError(f"EnvConfig.num_future={self.num_future}; use K >= 1")
        if self.num_envs < 1:
            raise ValueError(f"EnvConfig.num_envs={self.num_envs}; use N >= 1")
        if not (self.action_clip > 0 and math.isfinite(self.action_clip)):
            raise ValueError(f"EnvConfig.action_clip={self.action_clip}; use a finite value > 0")

    @property
    def reward_groups(self) -> tuple[str, ...]:
        """Group names in column order of the ``[N, G]`` reward."""
        return REWARD_GROUPS[self.stage]
