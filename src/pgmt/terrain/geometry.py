"""Collision geometry built from the height grid (the grid is the only source of height).

Two representations, chosen per family by ``TerrainConfig.collision``:

* ``"box"``: each grid vertex owns the square cell of side ``resolution_m`` around it (clipped
  to its tile), and equal-height cells are merged into few static boxes. Boxes may overlap; the
  surface is the highest box top, which equals the vertex height of the nearest vertex. Used for
  piecewise-constant tiles (flat, stairs, boxes, border): exact vertical risers, and robot
  capsules/spheres against boxes are closed-form ("primitive") pairs in MuJoCo and mujoco-warp.
* ``"hfield"``: MuJoCo heightfields on every k-th grid vertex, one per tile or one per tile
  quadrant, with k the coarsest stride whose triangulation reproduces every grid vertex
  (``hfield_layout``; the generator builds smooth tiles so that k = 4-5 works). Used for
  smooth tiles (slopes, rough), where boxes would need one geom per cell. Coarse cells matter:
  C MuJoCo makes one contact per touching prism and mujoco-warp runs its convex (GJK/EPA)
  path per prism under the robot geom, so a 0.05 m field costs ~3x a plane, a 0.2 m one ~1.2x.

Either way the simulated surface at a point lies between the lowest and highest of the four
grid vertices around it, and equals the grid at each vertex. All geoms are static (world body)
and shared by every simulated world; ``contype=1 conaffinity=2`` (robot geoms are 2/1).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from pgmt.terrain.config import FAMILIES
from pgmt.terrain.generator import triangulated_upsample

if TYPE_CHECKING:
    from pgmt.terrain.generator import Terrain

TERRAIN_CONTYPE = 1
TERRAIN_CONAFFINITY = 2
_FLAT_RANGE_M = 1e-6


def _cell_edges(n: int, start: float, step: float) -> np.ndarray:
    """Edges ``[n + 1]`` of the cells around ``n`` vertices at ``start + k * step``, clipped to
    the span from the first to the last vertex."""
    e = start + (np.arange(n + 1) - 0.5) * step
    e[0], e[-1] = start, start + (n - 1) * step
    return e


def cover_with_rectangles(h: np.ndarray) -> list[tuple[int, int, int, int, float]]:
    """Rectangles ``(iy0, iy1, ix0, ix1, top)`` (inclusive vertex ranges) whose union of
    ``max(top)`` reproduces the piecewise-constant patch ``h [ny, nx]`` exactly.

    Every vertex at height ``t`` is covered by a rectangle with top ``t`` that lies inside the
    region ``h >= t`` (so it never raises a lower vertex). Greedy: grow each rectangle in x,
    then in y, as far as the region allows.
    """
    out: list[tuple[int, int, int, int, float]] = []
    for top in np.unique(h):
        region = h >= top  # [ny, nx]
        todo = h == top
        while todo.any():
            iy, ix = np.unravel_index(np.argmax(todo), todo.shape)
            x0 = ix
            while x0 > 0 and region[iy, x0 - 1]:
                x0 -= 1
            x1 = ix
            while x1 + 1 < h.shape[1] and region[iy, x1 + 1]:
                x1 += 1
            y0 = iy
            while y0 > 0 and region[y0 - 1, x0 : x1 + 1].all():
                y0 -= 1
            y1 = iy
            while y1 + 1 < h.shape[0] and region[y1 + 1, x0 : x1 + 1].all():
                y1 += 1
            todo[y0 : y1 + 1, x0 : x1 + 1] = False
            out.append((int(y0), int(y1), int(x0), int(x1), float(top)))
    return out


def _add_boxes(
    spec: mujoco.MjSpec,
    name: str,
    h: np.ndarray,
    x0_w: float,
    y0_w: float,
    res: float,
    z_bottom: float,
    friction,
) -> int:
    """Boxes for the patch ``h [ny, nx]`` whose vertex (0, 0) is at world ``(x0_w, y0_w)``."""
    ex = _cell_edges(h.shape[1], x0_w, res)
    ey = _cell_edges(h.shape[0], y0_w, res)
    rects = cover_with_rectangles(h)
    for k, (iy0, iy1, ix0, ix1, top) in enumerate(rects):
        xa, xb, ya, yb = ex[ix0], ex[ix1 + 1], ey[iy0], ey[iy1 + 1]
        spec.worldbody.add_geom(
            name=f"{name}_b{k}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[(xa + xb) / 2, (ya + yb) / 2, (top + z_bottom) / 2],
            size=[(xb - xa) / 2, (yb - ya) / 2, (top - z_bottom) / 2],
            contype=TERRAIN_CONTYPE,
            conaffinity=TERRAIN_CONAFFINITY,
            friction=list(friction),
            rgba=[0.55, 0.55, 0.5, 1.0],
        )
    return len(rects)


def hfield_layout(p: np.ndarray, tol_m: float = 1e-5) -> tuple[int, bool]:
    """Coarsest lossless heightfield for the square patch ``p [n + 1, n + 1]``.

    Returns ``(stride, rotated)``: MuJoCo's triangulation of every ``stride``-th vertex (cells
    split along their (x0, y0)-(x1, y1) diagonal), in a heightfield turned by +90 deg about z
    when ``rotated`` (so its cells split along the world's other diagonal), reproduces every
    vertex of ``p`` within ``tol_m``. ``(1, False)`` always does.
    """
    n = p.shape[0] - 1
    for k in sorted((d for d in range(2, n + 1) if n % d == 0), reverse=True):
        for rotated in (False, True):
            local = _to_local(p, rotated)
            if np.abs(triangulated_upsample(local[::k, ::k], k) - local).max() <= tol_m:
                return k, rotated
    return 1, False


def _to_local(p: np.ndarray, rotated: bool) -> np.ndarray:
    """Patch in the heightfield's own index frame; turned +90 deg, local (r, c) = world (c, n - r)."""
    return p.T[::-1, :] if rotated else p


def _add_hfield(
    spec: mujoco.MjSpec,
    name: str,
    h: np.ndarray,
    x0_w: float,
    y0_w: float,
    res: float,
    z_bottom: float,
    friction,
) -> tuple[int, bool]:
    """One heightfield for the square patch ``h [n + 1, n + 1]`` (rows = y) whose vertex (0, 0)
    is at world ``(x0_w, y0_w)``; returns the ``hfield_layout`` it used."""
    k, rotated = hfield_layout(h)
    local = _to_local(h, rotated)[::k, ::k].astype(np.float64)
    lo, hi = float(h.min()), float(h.max())
    half = (h.shape[0] - 1) * res / 2
    spec.add_hfield(
        name=f"{name}_hf",
        size=[half, half, hi - lo, lo - z_bottom],
        nrow=local.shape[0],
        ncol=local.shape[1],
        userdata=((local - lo) / (hi - lo)).ravel().tolist(),  # MuJoCo wants [0, 1], row-major
    )
    c45 = float(np.sqrt(0.5))
    spec.worldbody.add_geom(
        name=f"{name}_hf",
        type=mujoco.mjtGeom.mjGEOM_HFIELD,
        hfieldname=f"{name}_hf",
        pos=[x0_w + half, y0_w + half, lo],
        quat=[c45, 0.0, 0.0, c45] if rotated else [1.0, 0.0, 0.0, 0.0],
        contype=TERRAIN_CONTYPE,
        conaffinity=TERRAIN_CONAFFINITY,
        friction=list(friction),
        rgba=[0.5, 0.6, 0.5, 1.0],
    )
    return k, rotated


def add_terrain_to_spec(terrain: Terrain, spec: mujoco.MjSpec, prefix: str = "terrain") -> dict:
    """Add ``terrain``'s static collision geoms to ``spec.worldbody``; returns geom counts."""
    if not isinstance(spec, mujoco.MjSpec):
        raise TypeError(f"spec is {type(spec).__name__}; pass a mujoco.MjSpec")
    g = terrain.heights
    res = terrain.resolution_m
    z_bottom = float(g.min()) - terrain.cfg.solid_depth_m
    fr = terrain.cfg.friction
    ox, oy = (float(v) for v in terrain.origin_xy_w)
    nb, nt = terrain.n_border, terrain.n_tile
    counts = {"box": 0, "hfield": 0}
    for lv in range(terrain.num_levels):
        for c in range(terrain.num_cols):
            rows, cols = terrain.tile_vertex_slices(lv, c)
            h = g[rows, cols]
            fam = FAMILIES[terrain.tile_family[lv, c]]
            x0, y0 = ox + cols.start * res, oy + rows.start * res
            name = f"{prefix}_L{lv}_C{c}"
            if terrain.cfg.collision[fam] == "hfield" and float(h.max() - h.min()) > _FLAT_RANGE_M:
                # one coarse heightfield for the tile if one fits it; else quadrants: each holds
                # one diagonal ridge of a pyramid, which one of the two triangulations fits
                whole = hfield_layout(h)[0] > 1 or nt % 2
                m = nt if whole else nt // 2
                for qy in range(0, nt, m):
                    for qx in range(0, nt, m):
                        q = h[qy : qy + m + 1, qx : qx + m + 1]
                        qname = f"{name}_q{qy // m}{qx // m}"
                        qx0, qy0 = x0 + qx * res, y0 + qy * res
                        if float(q.max() - q.min()) > _FLAT_RANGE_M:
                            _add_hfield(spec, qname, q, qx0, qy0, res, z_bottom, fr)
                            counts["hfield"] += 1
                        else:
                            counts["box"] += _add_boxes(spec, qname, q, qx0, qy0, res, z_bottom, fr)
            else:
                counts["box"] += _add_boxes(spec, name, h, x0, y0, res, z_bottom, fr)
    # Border strips (vertex ranges include the shared edge line with the tiles).
    ny, nx = g.shape
    strips = {
        "south": (slice(0, nb + 1), slice(0, nx)),
        "north": (slice(ny - nb - 1, ny), slice(0, nx)),
        "west": (slice(nb, ny - nb), slice(0, nb + 1)),
        "east": (slice(nb, ny - nb), slice(nx - nb - 1, nx)),
    }
    if nb > 0:
        for side, (rows, cols) in strips.items():
            h = g[rows, cols]
            x0, y0 = ox + cols.start * res, oy + rows.start * res
            counts["box"] += _add_boxes(
                spec, f"{prefix}_border_{side}", h, x0, y0, res, z_bottom, fr
            )
    return counts
