"""Terrain: one seeded height grid of family x level tiles, its MuJoCo collision geometry,
batched elevation maps and the level curriculum (see ``docs/terrain.md``).

The grid and its geometry need numpy and MuJoCo only; the batched torch parts (curriculum,
elevation maps) load on first use, so the torch-free tools (`pgmt.sim2sim`) can import this
package."""


from pgmt.lazy import lazy_attributes
from pgmt.terrain.config import FAMILIES, CurriculumConfig, ElevationConfig, TerrainConfig
from pgmt.terrain.generator import Terrain, generate_terrain

_TORCH_PARTS = {
    "TerrainCurriculum": "pgmt.terrain.curriculum",
    "ElevationMap": "pgmt.terrain.elevation",
    "HeightGrid": "pgmt.terrain.elevation",
}

__getattr__ = lazy_attributes(__name__, _TORCH_PARTS)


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
