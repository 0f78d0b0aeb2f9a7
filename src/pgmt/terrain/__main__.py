"""``python -m pgmt.terrain {preview,table}``: pictures, mesh export and the parameter table."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pgmt.terrain.config import TerrainConfig
from pgmt.terrain.families import table_markdown
from pgmt.terrain.generator import generate_terrain


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pgmt.terrain", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    pv = sub.add_parser("preview", help="write PNG pictures (and optionally an OBJ mesh)")
    pv.add_argument("--out", type=Path, required=True, help="output folder for the PNGs")
    pv.add_argument("--seed", type=int, default=0, help="terrain seed")
    pv.add_argument("--mesh", type=Path, default=None, help="also export the grid as this .obj")
    pv.add_argument("--mesh-stride", type=int, default=2, help="keep every n-th grid vertex")
    pv.add_argument("--tile-size-m", type=float, default=None, help="override the tile size (m)")
    pv.add_argument("--num-cols", type=int, default=None, help="override the number of columns")
    tb = sub.add_parser("table", help="print the per-family, per-level parameter table (markdown)")
    tb.add_argument("--levels", type=int, default=TerrainConfig().num_levels)
    args = ap.parse_args(argv)
    if args.cmd == "table":
        sys.stdout.write(table_markdown(args.levels))
        return 0
    from pgmt.terrain.preview import terrain_mesh, write_preview

    cfg = TerrainConfig()
    if args.tile_size_m is not None:
        cfg.tile_size_m = args.tile_size_m
    if args.num_cols is not None:
        cfg.num_cols = args.num_cols
    terrain = generate_terrain(cfg, args.seed)
    for p in write_preview(terrain, args.out):
        print(p)
    if args.mesh is not None:
        mesh = terrain_mesh(terrain, stride=args.mesh_stride)
        args.mesh.parent.mkdir(parents=True, exist_ok=True)
        mesh.export(args.mesh)
        print(f"{args.mesh} ({len(mesh.vertices)} vertices, {len(mesh.faces)} faces)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
