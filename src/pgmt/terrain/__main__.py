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
    bn = sub.add_parser("bench", help="G1 step cost on the terrain vs flat (C MuJoCo, mujoco-warp)")
    bn.add_argument("--worlds", type=int, default=32, help="worlds per C MuJoCo run")
    bn.add_argument("--steps", type=int, default=100, help="control steps per run")
    bn.add_argument("--repeats", type=int, default=3, help="runs per configuration (best kept)")
    bn.add_argument("--warp", action="store_true", help="also time mujoco-warp")
    bn.add_argument("--warp-worlds", type=int, default=8)
    bn.add_argument("--warp-device", default="cpu", help="'cpu' or 'cuda'")
    bn.add_argument("--warp-steps", type=int, default=20)
    bn.add_argument(
        "--warp-scenes", nargs="+", default=["flat", "terrain"], choices=["flat", "terrain"]
    )
    bn.add_argument("--skip-mujoco", action="store_true", help="only the mujoco-warp part")
    bn.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.cmd == "table":
        sys.stdout.write(table_markdown(args.levels))
        return 0
    if args.cmd == "bench":
        import json

        from pgmt.terrain.bench import bench_mjwarp, bench_mujoco

        terrain = generate_terrain(TerrainConfig(), args.seed)
        result = {}
        if not args.skip_mujoco:
            result["mujoco"] = bench_mujoco(
                terrain, args.worlds, args.steps, args.repeats, args.seed
            )
        if args.warp:
            result[f"mjwarp_{args.warp_device}"] = bench_mjwarp(
                terrain,
                args.warp_worlds,
                args.warp_steps,
                args.seed,
                tuple(args.warp_scenes),
                args.warp_device,
            )
        print(json.dumps(result, indent=1))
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
