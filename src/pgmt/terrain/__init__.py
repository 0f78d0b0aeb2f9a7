"""Terrain: one seeded height grid of family x level tiles, its MuJoCo collision geometry,
batched elevation maps and the level curriculum (see ``docs/terrain.md``)."""

from pgmt.terrain.config import FAMILIES, CurriculumConfig, ElevationConfig, TerrainConfig
from pgmt.terrain.curriculum import TerrainCurriculum
from pgmt.terrain.elevation import ElevationMap, HeightGrid
from pgmt.terrain.generator import Terrain, generate_terrain

__all__ = [
    "FAMILIES",
    "CurriculumConfig",
    "ElevationConfig",
    "ElevationMap",
    "HeightGrid",
    "Terrain",
    "TerrainConfig",
    "TerrainCurriculum",
    "generate_terrain",
]
