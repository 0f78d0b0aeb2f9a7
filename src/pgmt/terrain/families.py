"""Per-family, per-level terrain parameters: the single source of terrain difficulty.

Each parameter moves linearly from its L0 value to its top-level value. The G1-motivated top
values: stairs up to 0.23 m risers (real G1 stair demos use ~0.15-0.2 m steps), slopes up to
25 deg, rough ground up to 0.10 m peak to peak, boxes of 0.37-0.42 m at the top level (the
real robot climbed 0.37 m). ``python -m pgmt.terrain table`` prints this table as markdown.
"""

from __future__ import annotations

from dataclasses import dataclass

from pgmt.terrain.config import FAMILIES


@dataclass(frozen=True)
class Param:
    """One parameter: value at L0 and at the top level, unit, integer flag, meaning."""

    at_l0: float
    at_top: float
    unit: str
    meaning: str
    integer: bool = False


PARAMS: dict[str, dict[str, Param]] = {
    "flat": {},
    "slopes": {
        "slope_deg": Param(2.5, 25.0, "deg", "incline of the four pyramid faces"),
    },
    "stairs": {
        "step_height_m": Param(0.03, 0.23, "m", "riser height"),
        "tread_m": Param(0.40, 0.28, "m", "tread depth (step run)"),
    },
    "boxes": {
        "height_min_m": Param(0.03, 0.37, "m", "lowest box top above the ground"),
        "height_max_m": Param(0.06, 0.42, "m", "highest box top above the ground"),
        "num_boxes": Param(6, 14, "", "boxes per tile", integer=True),
        "side_min_m": Param(0.6, 0.6, "m", "shortest box side"),
        "side_max_m": Param(1.2, 1.2, "m", "longest box side"),
    },
    "rough": {
        "peak_to_peak_m": Param(0.01, 0.10, "m", "height range of the random lattice"),
        "cell_m": Param(0.2, 0.2, "m", "lattice spacing (planar triangles between lattice points)"),
    },
}

VARIANTS: dict[str, tuple[str, ...]] = {
    "flat": ("flat",),
    "slopes": ("pyramid", "pit"),
    "stairs": ("pyramid", "pit"),
    "boxes": ("boxes",),
    "rough": ("rough",),
}
"""Tile variants per family, alternating over that family's columns. ``pyramid``: the tile
centre is a raised platform (a robot leaving the centre goes down, one coming in goes up);
``pit``: the centre is sunken (leaving it goes up)."""

assert tuple(PARAMS) == FAMILIES


def level_params(family: str, level: int, num_levels: int = 10) -> dict[str, float]:
    """Parameters of ``family`` at ``level`` (0 = easiest, ``num_levels - 1`` = hardest)."""
    if family not in PARAMS:
        raise ValueError(f"unknown terrain family {family!r}; use one of {FAMILIES}")
    if num_levels < 2:
        raise ValueError(f"num_levels={num_levels} must be at least 2")
    if not 0 <= level < num_levels:
        raise ValueError(f"level={level} is outside [0, {num_levels - 1}]")
    t = level / (num_levels - 1)
    out: dict[str, float] = {}
    for name, p in PARAMS[family].items():
        v = p.at_l0 + t * (p.at_top - p.at_l0)
        out[name] = float(round(v)) if p.integer else v
    return out


def table_markdown(num_levels: int = 10) -> str:
    """Markdown table: one row per (family, parameter), one column per level."""
    head = "| family | parameter | unit | " + " | ".join(f"L{k}" for k in range(num_levels)) + " |"
    sep = "|" + "---|" * (3 + num_levels)
    rows = [head, sep]
    for fam in FAMILIES:
        if not PARAMS[fam]:
            rows.append(
                f"| {fam} | (none: z = 0) | | " + " | ".join("-" for _ in range(num_levels)) + " |"
            )
        for name, p in PARAMS[fam].items():
            vals = [level_params(fam, k, num_levels)[name] for k in range(num_levels)]
            cells = [f"{v:.0f}" if p.integer else f"{v:.3g}" for v in vals]
            rows.append(
                f"| {fam} | `{name}` ({p.meaning}) | {p.unit} | " + " | ".join(cells) + " |"
            )
    return "\n".join(rows) + "\n"
