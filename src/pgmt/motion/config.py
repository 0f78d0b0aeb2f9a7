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


FPS_RANGE_HZ = (1.0, 1000.0)
"""Frame rates (Hz) accepted for source files and for the output: anything outside is a wrong
unit or a corrupt value (and a tiny rate would resample into millions of frames)."""


def check_fps(fps: object, what: str) -> float:
    """``fps`` as a float when it is a finite number in `FPS_RANGE_HZ`; else a ValueError that
    names ``what``."""
    lo, hi = FPS_RANGE_HZ
    try:
        value = float(fps)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        value = float("nan")
    if isinstance(fps, bool) or not (lo <= value <= hi):  # NaN fails every comparison
        raise ValueError(f"{what}={fps!r}: use a frame rate (Hz) between {lo:g} and {hi:g}")
    return value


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
    min_root_height_m: float = -0.5
    """A pelvis (root) below this height (m, world z) in any frame is an error: the clip is under
    the ground (LAFAN1's lowest pelvis, lying on the floor, is at +0.03 m)."""
    max_root_distance_m: float = 1e4
    """A root coordinate (x, y or z) beyond ±this (m) in any frame is an error (corrupt values
    or another unit); LAFAN1 clips stay within 10 m of the origin."""
    max_root_speed_mps: float = 15.0
    """A root moving faster than this (m/s) between two consecutive source frames is a teleport
    and an error (a human sprint peaks near 10 m/s; LAFAN1's fastest frame is 5.6 m/s)."""
    quat_order_margin: float = 0.1
    """The root quaternion counts as read in the wrong component order (w first vs w last), an
    error, when rereading it in the other order raises the clip's mean up-alignment (cosine of
    the pelvis tilt from world up: 1 upright, -1 upside down) by more than this... (LAFAN1: the
    right order leads by at least 0.2 on every clip; 2 turns the check off)"""
    quat_order_min_up: float = 0.5
    """...to a mean of at least this (the reread clip must be mostly upright; LAFAN1's lowest
    mean, a fall-and-get-up clip, is 0.56)."""
    max_upside_down_fraction: float = 0.5
    """A clip whose pelvis is upside down in more than this share (0..1) of its frames is an
    error (LAFAN1: at most 13 %). 1 turns the check off; a clip that really is upside down (a
    handstand) needs ``quat_order_margin=2`` and ``max_feet_above_pelvis_fraction=1`` too, as a
    half turn reread in the other component order is upright."""
    max_feet_above_pelvis_fraction: float = 0.5
    """A clip whose feet are both above the pelvis (by FK, on up to 64 frames) in more than this
    share (0..1) of those frames is an error (LAFAN1: at most 8 %). 1 turns the check off."""
    degrees_threshold_rad: float = 6.2832
    """A joint angle beyond ±this (rad, 2π) cannot be a G1 joint in radians (every range lies
    within ±3.1 rad; LAFAN1's largest angle is 2.9 rad)..."""
    degrees_min_joints: int = 3
    """...and when at least this many joints pass it somewhere in the clip, the clip is taken to
    be in degrees: an error that suggests ``np.deg2rad``."""
    joint_limit_error_rad: float = 3.1416
    """A joint beyond its model range by more than this (rad, π) is an error, not a clip (wrong
    units or column order); smaller excesses are clipped with a warning."""
    max_duration_s: float = 3600.0
    """A clip longer than this (s, at its source frame rate) is refused before resampling, so a
    wrong frame rate cannot build millions of frames."""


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

    def __post_init__(self) -> None:
        check_fps(self.fps, "fps")
        if self.max_frames is not None and (
            isinstance(self.max_frames, bool) or not isinstance(self.max_frames, int)
            or self.max_frames < 2
        ):  # fmt: skip
            raise ValueError(
                f"max_frames={self.max_frames!r}: use an integer >= 2 (a clip needs 2 frames) "
                "or None for all frames"
            )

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
