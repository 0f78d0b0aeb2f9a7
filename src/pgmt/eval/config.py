"""Configuration of the matched evaluation protocol (no Hydra here; `pgmt.run` composes it)."""

from __future__ import annotations

from dataclasses import dataclass, field

from pgmt.terrain.config import FAMILIES


@dataclass
class EvalConfig:
    """Matched-episode evaluation: scale, seed and metric thresholds."""

    protocol_seed: int = 0
    """Seed of the episode specs (`pgmt.eval.protocol`); same seed = same episodes for every policy."""
    episodes_per_cell: int = 192
    """Episodes per (family, level) cell; 5 families x 10 levels x 192 = 9,600 in the paper."""
    families: list[str] = field(default_factory=lambda: list(FAMILIES))
    """Terrain families evaluated (names of `pgmt.terrain.FAMILIES`)."""
    levels: list[int] = field(default_factory=lambda: list(range(10)))
    """Terrain levels evaluated (0 = easiest, 9 = hardest, the "L9" column)."""
    horizon_s: float = 30.0
    """Episode horizon (s); reaching it without early termination counts as completion."""
    batch_size: int = 4096
    """Episodes simulated in lock-step per batch (does not change any episode's spec)."""
    contact_force_threshold_n: float = 5.0
    """Foot contact-force norm (N) above which the robot's foot counts as in contact."""
    result_name: str = "eval_result.json"
    """File name of the result JSON written into the run folder."""
    min_nonflat_share: float = 0.1
    """A non-flat family whose episodes' median share of reference frames with a foot on
    non-flat ground (`pgmt.envs.placement`) lies below this is refused before any episode
    runs: its terrain would hardly be met (in-place clips, a platform under the path)."""
    videos: int = 0
    """After the protocol, replay its ``videos`` worst and ``videos`` best episodes as MP4s
    in the run folder's ``videos/`` (extra ``video``; a missing renderer only warns)."""
    video_s: float = 10.0
    """Seconds of each of those videos (from the episode's start, at most the horizon)."""
    randomization: bool = True
    """True: every episode draws the trained domain randomisation from its seed (observation
    noise, actuator delay, pushes, friction, masses, start perturbations), as the paper's
    protocol does. False: the nominal robot and an uncorrupted elevation map, for comparing
    with a deployment-style loop (`pgmt.sim2sim`); results say so in
    ``protocol.randomization``."""
    held_frames: bool = False
    """False: every episode's reference moves for the whole horizon: start frames leave at
    least ``horizon_s`` of clip, and clips shorter than that are left out (an error if none is
    long enough). True: any clip and start frame, the last frame held to the horizon (how the
    short built-in clips can be evaluated; results say so in ``protocol.held_frames``)."""

    pushes: list[str] = field(default_factory=list)
    """Pushes and kicks in every episode, ``BODY:IMPULSE@TIME[:DIRECTION]`` (N s, s into the
    episode, deg from the heading; `pgmt.pushes.Push`), e.g. ``[pelvis:30@2]``: a 0.1-s
    horizontal force on the body. The result records them and each episode's recovery time
    from the first (``python -m pgmt.eval.recovery`` tabulates a sweep)."""

    def __post_init__(self) -> None:
        self.push_specs()  # refuses a malformed push before anything runs
        if self.episodes_per_cell < 1:
            raise ValueError(f"episodes_per_cell={self.episodes_per_cell} must be >= 1")
        if self.horizon_s <= 0:
            raise ValueError(f"horizon_s={self.horizon_s} must be > 0")
        if not self.families or not self.levels:
            raise ValueError("families and levels must be non-empty")
        if self.videos < 0 or self.video_s <= 0:
            raise ValueError(f"eval.videos={self.videos} must be >= 0 and eval.video_s="
                             f"{self.video_s} > 0")  # fmt: skip

    def push_specs(self) -> list:
        """`pushes` as `pgmt.pushes.Push` specs."""
        from pgmt.pushes import Push

        return [Push.parse(str(p)) for p in self.pushes]

    @property
    def num_episodes(self) -> int:
        """Total episodes = families x levels x episodes_per_cell."""
        return len(self.families) * len(self.levels) * self.episodes_per_cell

    def horizon_steps(self, control_dt: float) -> int:
        """Horizon in control steps at ``control_dt`` (s): ``round(horizon_s / control_dt)``."""
        return int(round(self.horizon_s / control_dt))
