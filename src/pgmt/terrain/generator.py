"""Height-grid terrain: tiles of five families x levels, generated from a seed.

Grid convention: ``heights[iy, ix]`` (float32, m, world z) is the terrain height at the vertex
``origin_xy_w + (ix, iy) * resolution_m``. Between vertices the terrain is bilinear
(``height_at``). Tile ``(level, col)`` sits in tile row ``level`` (along world y) and tile column
``col`` (along world x); every tile edge and the border around all tiles are at z = 0, so the
tiles join without steps. The terrain is centred on the world origin.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from pgmt.terrain.config import FAMILIES, TerrainConfig
from pgmt.terrain.families import VARIANTS, level_params

if TYPE_CHECKING:
    import mujoco

_EPS = 1e-9


def _steps(length_m: float, resolution_m: float, name: str) -> int:
    n = round(length_m / resolution_m)
    if n < 0 or abs(n * resolution_m - length_m) > 1e-6:
        raise ValueError(
            f"{name}={length_m} m is not a non-negative multiple of resolution_m={resolution_m}; "
            "choose a multiple"
        )
    return n


def column_families(cfg: TerrainConfig) -> list[str]:
    """Family of each tile column: shares by largest remainder, grouped in ``FAMILIES`` order."""
    unknown = set(cfg.proportions) - set(FAMILIES)
    if unknown:
        raise ValueError(f"unknown families {sorted(unknown)} in proportions; use {FAMILIES}")
    shares = np.array([max(0.0, float(cfg.proportions.get(f, 0.0))) for f in FAMILIES])
    if shares.sum() <= 0:
        raise ValueError(f"proportions={cfg.proportions} has no positive share")
    if cfg.num_cols < 1:
        raise ValueError(f"num_cols={cfg.num_cols} must be at least 1")
    ideal = shares / shares.sum() * cfg.num_cols
    counts = np.floor(ideal).astype(int)
    for k in np.argsort(-(ideal - counts), kind="stable")[: cfg.num_cols - counts.sum()]:
        counts[k] += 1
    # A family with a positive share gets a column while there are columns to take.
    for k in np.flatnonzero((shares > 0) & (counts == 0)):
        donor = int(np.argmax(counts))
        if counts[donor] > 1:
            counts[donor] -= 1
            counts[k] += 1
    return [f for f, n in zip(FAMILIES, counts, strict=True) for _ in range(n)]


class Terrain:
    """One shared height grid laid out as tiles (see the module docstring for conventions)."""

    FAMILIES: tuple[str, ...] = FAMILIES

    def __init__(
        self,
        cfg: TerrainConfig,
        seed: int,
        heights: np.ndarray,
        tile_family: np.ndarray,
        tile_level: np.ndarray,
        tile_variant: list[list[str]],
        tile_params: list[list[dict[str, float]]],
    ) -> None:
        self.cfg = cfg
        self.seed = int(seed)
        self.heights = heights  # [H, W] float32, m
        self.resolution_m = float(cfg.resolution_m)
        self.tile_size_m = float(cfg.tile_size_m)
        self.n_tile = _steps(cfg.tile_size_m, cfg.resolution_m, "tile_size_m")
        self.n_border = _steps(cfg.border_m, cfg.resolution_m, "border_m")
        h, w = heights.shape
        self.origin_xy_w = np.array(
            [-(w - 1) * self.resolution_m / 2, -(h - 1) * self.resolution_m / 2]
        )  # [2], world xy of vertex (0, 0)
        self.tile_family = tile_family  # [L, C] int64 index into FAMILIES
        self.tile_level = tile_level  # [L, C] int64
        self.tile_variant = tile_variant  # [L][C] str, see families.VARIANTS
        self.tile_params = tile_params  # [L][C] dict, see families.PARAMS

    @property
    def num_levels(self) -> int:
        return int(self.tile_family.shape[0])

    @property
    def num_cols(self) -> int:
        return int(self.tile_family.shape[1])

    def family_columns(self, family: str) -> np.ndarray:
        """Tile columns of ``family`` (int64, possibly empty)."""
        if family not in FAMILIES:
            raise ValueError(f"unknown terrain family {family!r}; use one of {FAMILIES}")
        return np.flatnonzero(self.tile_family[0] == FAMILIES.index(family))

    def tile_vertex_slices(self, level: int, col: int) -> tuple[slice, slice]:
        """``(rows, cols)`` of ``heights`` covering tile ``(level, col)`` (edges included)."""
        iy0 = self.n_border + level * self.n_tile
        ix0 = self.n_border + col * self.n_tile
        return slice(iy0, iy0 + self.n_tile + 1), slice(ix0, ix0 + self.n_tile + 1)

    def tile_center_w(self, level: int | np.ndarray, col: int | np.ndarray) -> np.ndarray:
        """World xy of tile centres; scalars give ``[2]``, arrays ``[..., 2]``."""
        level, col = np.broadcast_arrays(np.asarray(level), np.asarray(col))
        c = self.n_border + (np.stack([col, level], axis=-1) + 0.5) * self.n_tile
        return self.origin_xy_w + c * self.resolution_m

    def height_at(self, xy_w: np.ndarray) -> np.ndarray:
        """Bilinear terrain height (m) at world points ``xy_w [..., 2]``; clamped at the grid edge."""
        xy = np.asarray(xy_w, dtype=np.float64)
        if xy.shape[-1] != 2:
            raise ValueError(f"xy_w has shape {xy.shape}; the last dimension must be 2 (x, y)")
        h, w = self.heights.shape
        f = (xy - self.origin_xy_w) / self.resolution_m
        fx = np.clip(f[..., 0], 0.0, w - 1)
        fy = np.clip(f[..., 1], 0.0, h - 1)
        ix = np.minimum(np.floor(fx).astype(np.int64), w - 2)
        iy = np.minimum(np.floor(fy).astype(np.int64), h - 2)
        tx, ty = fx - ix, fy - iy
        g = self.heights.astype(np.float64)
        return (
            g[iy, ix] * (1 - tx) * (1 - ty)
            + g[iy, ix + 1] * tx * (1 - ty)
            + g[iy + 1, ix] * (1 - tx) * ty
            + g[iy + 1, ix + 1] * tx * ty
        )

    def tile_at(self, xy_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(level, col)`` of the tile under world points ``xy_w [..., 2]``; -1 on the border."""
        f = (np.asarray(xy_w, dtype=np.float64) - self.origin_xy_w) / self.resolution_m
        t = np.floor((f - self.n_border) / self.n_tile).astype(np.int64)
        col, level = t[..., 0], t[..., 1]
        inside = (col >= 0) & (col < self.num_cols) & (level >= 0) & (level < self.num_levels)
        return np.where(inside, level, -1), np.where(inside, col, -1)

    def add_to_spec(self, spec: mujoco.MjSpec, prefix: str = "terrain") -> dict[str, int]:
        """Add the collision geometry built from ``heights`` to ``spec``'s world body.

        Returns the number of geoms added by kind (``{"box": .., "hfield": ..}``)."""
        from pgmt.terrain.geometry import add_terrain_to_spec

        return add_terrain_to_spec(self, spec, prefix=prefix)


def triangulated_upsample(coarse: np.ndarray, k: int) -> np.ndarray:
    """Fine vertices ``[(m - 1) * k + 1, ...]`` of coarse vertices ``[m, n]`` (rows = y) under
    MuJoCo's heightfield triangulation: each cell splits along its (x0, y0)-(x1, y1) diagonal
    (as ``mj_ray`` and the heightfield collision of MuJoCo and mujoco-warp do)."""
    if k == 1:
        return coarse.astype(np.float64)
    ny, nx = coarse.shape
    fy = np.arange((ny - 1) * k + 1) / k
    fx = np.arange((nx - 1) * k + 1) / k
    iy = np.minimum(np.floor(fy).astype(int), ny - 2)[:, None]
    ix = np.minimum(np.floor(fx).astype(int), nx - 2)[None, :]
    ty, tx = fy[:, None] - iy, fx[None, :] - ix
    c = coarse.astype(np.float64)
    h00, h10, h01, h11 = c[iy, ix], c[iy, ix + 1], c[iy + 1, ix], c[iy + 1, ix + 1]
    below = h00 + tx * (h10 - h00) + ty * (h11 - h10)  # triangle (x0,y0), (x1,y0), (x1,y1)
    above = h00 + ty * (h01 - h00) + tx * (h11 - h01)  # triangle (x0,y0), (x0,y1), (x1,y1)
    return np.where(tx >= ty, below, above)


def _tile_heights(
    family: str, variant: str, p: dict[str, float], cfg: TerrainConfig, rng: np.random.Generator
) -> np.ndarray:
    """Heights ``[n + 1, n + 1]`` of one tile, indexed ``[iv, iu]`` (v = y, u = x from the centre)."""
    n = _steps(cfg.tile_size_m, cfg.resolution_m, "tile_size_m")
    half = cfg.tile_size_m / 2
    inner = half - cfg.tile_margin_m  # outside: the flat z = 0 edge band
    plat = cfg.platform_half_m
    if not 0 < plat < inner:
        raise ValueError(
            f"platform_half_m={plat} must lie in (0, tile_size_m / 2 - tile_margin_m = {inner})"
        )
    s = np.linspace(-half, half, n + 1)
    u, v = np.meshgrid(s, s)  # [n + 1, n + 1], indexed [iv, iu]
    d = np.maximum(np.abs(u), np.abs(v))  # Chebyshev distance from the centre
    sign = -1.0 if variant == "pit" else 1.0
    if family == "flat":
        return np.zeros_like(u)
    if family == "slopes":
        run = np.clip(inner - d, 0.0, inner - plat)
        return sign * math.tan(math.radians(p["slope_deg"])) * run
    if family == "stairs":
        tread = p["tread_m"]
        n_steps = math.floor((inner - plat) / tread + _EPS)
        k = np.clip(np.ceil((inner - d) / tread - _EPS), 0, n_steps)
        return sign * p["step_height_m"] * k
    if family == "boxes":
        h = np.zeros_like(u)
        for _ in range(int(p["num_boxes"])):
            for _attempt in range(100):
                sx, sy = rng.uniform(p["side_min_m"], p["side_max_m"], size=2)
                lim_x, lim_y = inner - sx / 2, inner - sy / 2
                cx, cy = rng.uniform(-lim_x, lim_x), rng.uniform(-lim_y, lim_y)
                # keep the spawn platform (plus a 0.1 m gap) free
                if abs(cx) < plat + 0.1 + sx / 2 and abs(cy) < plat + 0.1 + sy / 2:
                    continue
                top = rng.uniform(p["height_min_m"], p["height_max_m"])
                inside = (np.abs(u - cx) <= sx / 2) & (np.abs(v - cy) <= sy / 2)
                h = np.where(inside, np.maximum(h, top), h)
                break
        return h
    if family == "rough":
        # Random lattice anchored at the tile corner, faded to 0 towards the edge band, then
        # filled in with MuJoCo's heightfield triangulation: the fine grid is then exactly a
        # coarse heightfield (geometry.py finds that stride and builds a cheap hfield).
        k = _steps(p["cell_m"], cfg.resolution_m, "rough cell_m")
        if n % k:
            raise ValueError(
                f"rough cell_m={p['cell_m']} must divide tile_size_m={cfg.tile_size_m}"
            )
        m = n // k
        lat = np.linspace(-half, half, m + 1)
        lu, lv = np.meshgrid(lat, lat)
        ld = np.maximum(np.abs(lu), np.abs(lv))
        fade = np.clip((inner - p["cell_m"] - ld) / 0.4, 0.0, 1.0)  # 0 within one cell of the band
        lattice = rng.uniform(-0.5, 0.5, size=(m + 1, m + 1)) * p["peak_to_peak_m"] * fade
        return triangulated_upsample(lattice, k)
    raise ValueError(f"unknown terrain family {family!r}; use one of {FAMILIES}")


def generate_terrain(cfg: TerrainConfig, seed: int) -> Terrain:
    """Build the tiled height grid; the same ``cfg`` and ``seed`` give the same terrain."""
    if not isinstance(cfg, TerrainConfig):
        raise TypeError(f"cfg is {type(cfg).__name__}; pass a pgmt.terrain.TerrainConfig")
    if cfg.resolution_m <= 0:
        raise ValueError(f"resolution_m={cfg.resolution_m} must be positive")
    bad = {f: g for f, g in cfg.collision.items() if g not in ("box", "hfield")}
    if bad or set(cfg.collision) != set(FAMILIES):
        raise ValueError(
            f"collision={cfg.collision} must map each of {FAMILIES} to 'box' or 'hfield'"
        )
    n_tile = _steps(cfg.tile_size_m, cfg.resolution_m, "tile_size_m")
    n_border = _steps(cfg.border_m, cfg.resolution_m, "border_m")
    _steps(cfg.tile_margin_m, cfg.resolution_m, "tile_margin_m")
    if cfg.num_levels < 2:
        raise ValueError(f"num_levels={cfg.num_levels} must be at least 2")
    cols = column_families(cfg)
    num_l, num_c = cfg.num_levels, len(cols)
    heights = np.zeros((num_l * n_tile + 2 * n_border + 1, num_c * n_tile + 2 * n_border + 1))
    tile_family = np.empty((num_l, num_c), dtype=np.int64)
    tile_level = np.empty((num_l, num_c), dtype=np.int64)
    variants: list[list[str]] = [[""] * num_c for _ in range(num_l)]
    params: list[list[dict[str, float]]] = [[{}] * num_c for _ in range(num_l)]
    for c, fam in enumerate(cols):
        k_in_family = cols[:c].count(fam)
        variant = VARIANTS[fam][k_in_family % len(VARIANTS[fam])]
        for lv in range(num_l):
            p = level_params(fam, lv, num_l)
            rng = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, lv, c]))
            h = _tile_heights(fam, variant, p, cfg, rng)
            iy0, ix0 = n_border + lv * n_tile, n_border + c * n_tile
            heights[iy0 : iy0 + n_tile + 1, ix0 : ix0 + n_tile + 1] = h
            tile_family[lv, c] = FAMILIES.index(fam)
            tile_level[lv, c] = lv
            variants[lv][c] = variant
            params[lv][c] = p
    return Terrain(cfg, seed, heights.astype(np.float32), tile_family, tile_level, variants, params)
