"""Shared small terrain for the terrain tests (6 m tiles, every family, both stairs variants)."""

from __future__ import annotations

import functools

from pgmt.terrain import TerrainConfig, generate_terrain

SMALL_PROPORTIONS = {"flat": 1, "slopes": 2, "stairs": 2, "boxes": 1, "rough": 1}


def small_config(**overrides) -> TerrainConfig:
    kw = dict(tile_size_m=6.0, num_cols=7, border_m=1.0, proportions=dict(SMALL_PROPORTIONS))
    kw.update(overrides)
    return TerrainConfig(**kw)


@functools.lru_cache(maxsize=4)
def small_terrain(seed: int = 3):
    return generate_terrain(small_config(), seed)
