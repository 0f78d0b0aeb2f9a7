"""Pictures and mesh export of a terrain (matplotlib, trimesh)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pgmt.terrain.config import FAMILIES
from pgmt.terrain.generator import Terrain


def plot_overview(terrain: Terrain, path: Path) -> Path:
    """Whole grid as a height image, each tile labelled ``family/variant Lk``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = terrain.heights
    h, w = g.shape
    r = terrain.resolution_m
    ox, oy = terrain.origin_xy_w
    extent = (ox, ox + (w - 1) * r, oy, oy + (h - 1) * r)
    from matplotlib.colors import LightSource, Normalize

    fig, ax = plt.subplots(figsize=(12, 11))
    cmap, norm = plt.get_cmap("viridis"), Normalize(float(g.min()), float(g.max()))
    # hill-shaded colours so that low features (boxes, rough ground) show next to 2 m stairs
    rgb = LightSource(azdeg=315, altdeg=35).shade(
        g.astype(np.float64), cmap=cmap, norm=norm, vert_exag=2.0, dx=r, dy=r, blend_mode="soft"
    )
    ax.imshow(rgb, origin="lower", extent=extent, interpolation="nearest")
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=ax, label="height z (m)", shrink=0.8)
    for lv in range(terrain.num_levels):
        for c in range(terrain.num_cols):
            x, y = terrain.tile_center_w(lv, c)
            fam = FAMILIES[terrain.tile_family[lv, c]]
            var = terrain.tile_variant[lv][c]
            label = fam if var in (fam, "boxes", "rough", "flat") else f"{fam}/{var}"
            ax.text(
                x,
                y,
                f"{label}\nL{lv}",
                ha="center",
                va="center",
                fontsize=6,
                bbox={"boxstyle": "round", "fc": "white", "alpha": 0.7, "lw": 0},
            )
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world y (m)")
    ax.set_title(f"terrain seed {terrain.seed}: rows = levels, columns = families")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_family(terrain: Terrain, family: str, levels: tuple[int, ...], path: Path) -> Path:
    """3D surfaces of the first tile of ``family`` at each of ``levels``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LightSource

    cols = terrain.family_columns(family)
    if cols.size == 0:
        raise ValueError(f"terrain has no {family!r} column; give it a positive proportion")
    fig = plt.figure(figsize=(5 * len(levels), 5))
    r = terrain.resolution_m
    for k, lv in enumerate(levels):
        rows, cs = terrain.tile_vertex_slices(lv, int(cols[0]))
        z = terrain.heights[rows, cs].astype(np.float64)
        s = np.arange(z.shape[0]) * r - terrain.tile_size_m / 2
        xx, yy = np.meshgrid(s, s)
        ax = fig.add_subplot(1, len(levels), k + 1, projection="3d")
        ls = LightSource(azdeg=315, altdeg=45)
        lo, hi = float(z.min()), float(z.max())
        pad = max(0.05, 0.1 * (hi - lo))
        rgb = ls.shade(
            z,
            cmap=plt.get_cmap("viridis"),
            vert_exag=1.0,
            blend_mode="soft",
            vmin=lo - pad,
            vmax=hi + pad,
        )
        stride = max(1, z.shape[0] // 60)
        ax.plot_surface(
            xx,
            yy,
            z,
            facecolors=rgb,
            rstride=stride,
            cstride=stride,
            linewidth=0,
            antialiased=False,
            shade=False,
        )
        span = terrain.tile_size_m / 2
        ax.set_xlim(-span, span)
        ax.set_ylim(-span, span)
        ax.set_zlim(lo - pad, hi + pad)
        ax.set_box_aspect((1, 1, 0.5))
        exag = 0.5 * 2 * span / (hi - lo + 2 * pad)  # drawn z scale over drawn xy scale
        p = terrain.tile_params[lv][int(cols[0])]
        desc = ", ".join(f"{n}={v:.3g}" for n, v in p.items() if not n.startswith("side"))
        var = terrain.tile_variant[lv][int(cols[0])]
        ax.set_title(f"{family}/{var} L{lv} (z drawn x{exag:.1f})\n{desc}", fontsize=8)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def terrain_mesh(terrain: Terrain, stride: int = 1):
    """``trimesh.Trimesh`` of the height grid (two triangles per cell, every ``stride`` vertex)."""
    import trimesh

    if stride < 1:
        raise ValueError(f"stride={stride} must be at least 1")
    g = terrain.heights[::stride, ::stride].astype(np.float64)
    h, w = g.shape
    r = terrain.resolution_m * stride
    ox, oy = terrain.origin_xy_w
    xx, yy = np.meshgrid(ox + np.arange(w) * r, oy + np.arange(h) * r)
    verts = np.stack([xx.ravel(), yy.ravel(), g.ravel()], axis=1)
    idx = np.arange(h * w).reshape(h, w)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])  # counter-clockwise
    return trimesh.Trimesh(vertices=verts, faces=faces, process=False)


def write_preview(
    terrain: Terrain, out_dir: Path, levels: tuple[int, ...] | None = None
) -> list[Path]:
    """Overview PNG plus one PNG per family (levels L0, L5, L9 by default); returns the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    top = terrain.num_levels - 1
    levels = levels or tuple(sorted({0, min(5, top), top}))
    paths = [plot_overview(terrain, out_dir / "terrain_overview.png")]
    for fam in FAMILIES:
        if terrain.family_columns(fam).size:
            paths.append(plot_family(terrain, fam, levels, out_dir / f"terrain_{fam}.png"))
    return paths
