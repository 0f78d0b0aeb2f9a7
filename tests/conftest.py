"""Fixtures shared by several test modules."""

from __future__ import annotations

import pytest

from pgmt.motion.library import MotionLibrary
from pgmt.motion.process import process_clip
from pgmt.motion.testing import synthetic_raw_clip
from pgmt.terrain import TerrainConfig, generate_terrain


@pytest.fixture(scope="module")
def two_clip_world():
    """``(terrain, library)``: a small 3-level, 5-column terrain of 4 m tiles and two
    synthetic 120-frame clips walking at 0.2 and 0.5 m/s."""
    terrain = generate_terrain(
        TerrainConfig(tile_size_m=4.0, num_levels=3, num_cols=5, border_m=1.0), seed=0
    )
    clips = [
        process_clip(synthetic_raw_clip(num_frames=120, name=f"c{i}", speed=s))
        for i, s in enumerate((0.2, 0.5))
    ]
    return terrain, MotionLibrary(clips)
