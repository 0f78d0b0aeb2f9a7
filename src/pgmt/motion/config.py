"""Configuration dataclasses of the motion library (no Hydra here; `pgmt.run` composes them)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path


def default_cache_dir() -> Path:
    """Cache folder of processed clips: ``$PGMT_CACHE_DIR/motions`` or ``~/.cache/pgmt/motions``."""
    root = os.environ.get("PGMT_CACHE_DIR")
    if root:
        return Path(root).expanduser() / "motions"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "pgmt" / "motions"


@dataclass
class ContactConfig:
    """Rule for reference foot-contact labels (see `pgmt.motion.process.foot_contacts`)."""

    height_threshold_m: float = 0.03
    """A foot is in contact when one of its sole points (the lowest points of its collision
    capsules) is at most this far (m) above the clip's ground estimate..."""
    speed_threshold_mps: float = 0.35
    """...and that point moves slower than this (m/s, 3-D speed)."""
    ground_percentile: float = 1.0
    """Percentile (%) of the per-frame lowest sole point used as the clip's ground estimate."""
    min_run_frames: int = 2
    """Contact or flight runs shorter than this (frames at the output rate) are merged into
    their neighbours (removes single-frame flicker)."""


@dataclass
class ValidationConfig:
    """Thresholds for checking and repairing imported clips (see `pgmt.motion.process`)."""

    quat_norm_warn: float = 1e-3
    """Quaternions whose norm differs from 1 by more than this are renormalised with a warning
    (smaller deviations, e.g. from rounding in text files, are renormalised silently)."""
    quat_norm_error: float = 0.1
    """Quaternions whose norm differs from 1 by more than this are rejected (error)."""
    joint_limit_tol_rad: float = 1e-4
    """Joint angles beyond the model's range by more than this (rad) count as violations; all
    values outside the range are clipped to it."""
    body_check_warn_m: float = 0.01
    """When a file carries body positions, FK of its joints through the pgmt G1 must agree with
    them: a median disagreement above this (m) warns..."""
    body_check_error_m: float = 0.1
    """...and above this (m) is an error (wrong joint order or a different robot)."""


@dataclass
class MotionConfig:
    """Which motions to load and how to process them."""

    dataset: str | list[str] | None = "builtin"
    """A file, a folder, a glob, a text file listing paths (one per line), ``"builtin"``, or a
    list of any of these. ``motion=lafan1`` reads it from ``$PGMT_LAFAN1_DIR``."""
    fps: float = 50.0
    """Output frame rate (Hz) = the control rate; every clip is resampled to it."""
    cache_dir: str | None = None
    """Folder of processed-clip npz files; ``None`` = `default_cache_dir()`."""
    max_frames: int | None = None
    """Import at most this many source frames per clip (``None`` = all)."""
    tag: str | None = None
    """Behaviour tag given to imported clips; ``None`` = ``tag_rules``, else a heuristic guess
    from the motion."""
    tag_rules: dict[str, str] = field(default_factory=dict)
    """Clip-name glob -> behaviour tag (the clip's motion group), first match wins, e.g.
    ``{"walk*": "locomotion"}``; clips no rule matches keep the file's or the heuristic tag."""
    contacts: ContactConfig = field(default_factory=ContactConfig)
    """Reference foot-contact rule."""
    validation: ValidationConfig = field(default_factory=ValidationConfig)
    """Bad-input thresholds."""

    def resolved_cache_dir(self) -> Path:
        """The cache folder as a path (config value or the default)."""
        return Path(self.cache_dir).expanduser() if self.cache_dir else default_cache_dir()


@dataclass
class SamplerConfig:
    """Adaptive start-state sampling by failure (see `pgmt.motion.sampler.AdaptiveSampler`)."""

    bin_length_s: float = 1.0
    """Length (s) of the time bins each clip is cut into."""
    uniform_floor: float = 0.2
    """Share (0..1) of the sampling probability spread uniformly over all frames, so every
    segment keeps being seen."""
    ema_alpha: float = 0.001
    """Weight of the newest failure counts in the per-bin exponential moving average, per
    `AdaptiveSampler.record` call (call it once per control step: 0.001 ≈ a memory of 1000
    steps = 20 s at 50 Hz)."""
    kernel_bins: int = 3
    """Failures in a bin also raise the probability of this many bins before it (the cause of a
    fall usually lies a little earlier)."""
    kernel_decay: float = 0.5
    """Weight ratio between consecutive bins of that causal kernel (1 = flat)."""
