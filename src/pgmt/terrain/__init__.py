"""Terrain: one seeded height grid of family x level tiles, its MuJoCo collision geometry,
batched elevation maps and the level curriculum (see ``docs/terrain.md``).

The grid and its geometry need numpy and MuJoCo only; the batched torch parts (curriculum,
elevation maps) load on first use, so the torch-free tools (`pgmt.sim2sim`) can import this
package."""

import importlib

from pgmt.terrain.config import FAMILIES, CurriculumConfig, ElevationConfig, TerrainConfig
from pgmt.terrain.generator import Terrain, generate_terrain

_TORCH_PARTS = {
    "TerrainCurriculum": "pgmt.terrain.curriculum",
    "ElevationMap": "pgmt.terrain.elevation",
    "HeightGrid": "pgmt.terrain.elevation",
}


def __getattr__(name: str):
    if name in _TORCH_PARTS:
        return getattr(importlib.import_module(_TORCH_PARTS[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
