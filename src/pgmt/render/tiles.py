"""Naming a terrain tile on the command line: ``FAMILY:LEVEL`` (e.g. ``stairs:5``)."""

from __future__ import annotations

from pgmt.terrain.config import FAMILIES


def parse_tile(text: str) -> tuple[str, int]:
    """``(family, level)`` of ``"FAMILY:LEVEL"`` (``"flat"`` alone means level 0); ValueError
    naming the accepted form otherwise."""
    family, _, level = text.strip().partition(":")
    if family not in FAMILIES:
        raise ValueError(
            f"{text!r}: the family must be one of {', '.join(FAMILIES)} (e.g. stairs:5)"
        )
    if not level:
        if family != "flat":
            raise ValueError(f"{text!r}: name the level too, e.g. {family}:5")
        return family, 0
    try:
        value = int(level)
    except ValueError:
        value = -1
    if value < 0:
        raise ValueError(f"{text!r}: the level must be an integer >= 0 (e.g. {family}:5)")
    return family, value


def pick_tile(terrain, family: str, level: int, seed: int = 0) -> tuple[int, int]:
    """``(level, column)`` of a ``family`` tile at ``level`` of ``terrain`` (the family's
    columns taken in turn by ``seed``); ValueError naming what the terrain has otherwise."""
    if not 0 <= level < terrain.num_levels:
        raise ValueError(
            f"terrain level {level}: this terrain has levels 0..{terrain.num_levels - 1}"
        )
    cols = terrain.family_columns(family)
    if len(cols) == 0:
        have = [f for f in FAMILIES if len(terrain.family_columns(f))]
        raise ValueError(f"this terrain has no {family} tiles; it has {', '.join(have)}")
    return int(level), int(cols[seed % len(cols)])
