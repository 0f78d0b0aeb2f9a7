"""Settings of the paper artifacts (tables and figures)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class PaperConfig:
    """How `pgmt.paper` draws the figures."""

    ema_alpha: float = 0.02
    """Weight of the newest value in the critic figure's causal EMA,
    ``ema_i = alpha * x_i + (1 - alpha) * ema_{i-1}`` (about a 1/alpha-iteration window)."""
    max_iteration: int | None = 10_000
    """Critic-figure curves are cut after this global PPO iteration (None: keep all)."""
    l9_level: int = 9
    """Terrain level of the ablation figure's L9 panels."""
    motion_group_families: list[str] = field(
        default_factory=lambda: ["slopes", "stairs", "boxes", "rough"]
    )
    """Families shown in panel (b) (L9 motion-group differences); flat ground is left out."""
    dpi: int = 150
    """Resolution of the PNG outputs (dots per inch)."""

    def __post_init__(self) -> None:
        if not 0.0 < self.ema_alpha <= 1.0:
            raise ValueError(f"ema_alpha={self.ema_alpha} must be in (0, 1]")
