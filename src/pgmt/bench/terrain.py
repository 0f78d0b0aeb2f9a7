"""Step cost of the G1 on the full terrain against a flat floor (``python -m pgmt.bench terrain``).

C MuJoCo (``pgmt.sim`` ``mujoco`` backend, one thread): worlds stand in the default pose at
random points of every tile (feet over slopes, risers, box edges and rough ground), and are
put back every ``reset_every`` control steps before they topple; the flat run puts the same
number of worlds on the floor plane. CPU time (``time.process_time``) of the ``step`` calls only,
best of ``repeats``. mujoco-warp (``--warp-device cpu`` or ``cuda``): ``make_sim`` + first
``reset`` and the first ``step`` (where kernels compile), and the steps/s after them.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from pgmt.terrain.config import FAMILIES
from pgmt.terrain.generator import Terrain


def random_poses(terrain: Terrain, n: int, seed: int, families: tuple[str, ...] = FAMILIES):
    """``qpos [n, 36]`` float32: default standing pose at uniform points of tiles of ``families``
    (inside each tile's edge band), pelvis at the highest ground within 0.25 m + standing height."""
    from pgmt import robot

    rng = np.random.default_rng(seed)
    cols = np.concatenate([terrain.family_columns(f) for f in families])
    lv = rng.integers(0, terrain.num_levels, n)
    col = rng.choice(cols, n)
    half = terrain.tile_size_m / 2 - terrain.cfg.tile_margin_m
    xy = terrain.tile_center_w(lv, col) + rng.uniform(-half + 0.3, half - 0.3, (n, 2))
    ang = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = xy[:, None] + 0.25 * np.stack([np.cos(ang), np.sin(ang)], -1)[None]  # [n, 12, 2]
    ground = np.maximum(terrain.height_at(ring).max(1), terrain.height_at(xy))
    qpos = np.zeros((n, 7 + robot.NUM_JOINTS), np.float32)
    qpos[:, :2] = xy
    qpos[:, 2] = ground + robot.DEFAULT_ROOT_HEIGHT + 0.01
    qpos[:, 3] = 1.0
    qpos[:, 7:] = np.asarray(robot.DEFAULT_JOINT_POS)
    return torch.from_numpy(qpos)


def time_sim(sim, qpos: torch.Tensor, steps: int, reset_every: int, repeats: int) -> dict:
    """Best CPU seconds per physics step over ``repeats`` runs of ``steps`` control steps."""
    from pgmt import robot

    n = sim.num_worlds
    ids = torch.arange(n)
    qvel = torch.zeros(n, 6 + robot.NUM_JOINTS)
    target = torch.tensor(list(robot.DEFAULT_JOINT_POS), dtype=torch.float32).expand(n, -1)
    best = float("inf")
    contacts = []
    for _ in range(repeats):
        spent = 0.0
        for k in range(steps):
            if k % reset_every == 0:
                sim.reset(ids, qpos, qvel)
            t0 = time.process_time()
            sim.step(target)
            spent += time.process_time() - t0
        best = min(best, spent)
        contacts.append(_ncon(sim))
    phys = steps * sim.decimation * n
    return {"us_per_physics_step": 1e6 * best / phys, "physics_steps_per_s": phys / best,
            "ncon_mean": float(np.mean(contacts))}  # fmt: skip


def _ncon(sim) -> float:
    batch = getattr(sim, "_batch", None)
    if batch is None:
        return float("nan")
    return float(np.mean(np.asarray(batch.bind("ncon"))))


def bench_mujoco(terrain: Terrain, worlds: int, steps: int, repeats: int, seed: int) -> dict:
    """C MuJoCo: flat floor vs the full terrain vs each family's tiles."""
    from pgmt.sim import build_scene, make_sim

    flat_model, terrain_model = build_scene(None), build_scene(terrain)
    out = {"ngeom_flat": flat_model.ngeom, "ngeom_terrain": terrain_model.ngeom}
    flat_q = random_poses(terrain, worlds, seed)
    flat_q[:, :2] = 0.0
    flat_q[:, 2] = _standing_height()
    runs = {
        "flat": (flat_model, flat_q),
        "terrain": (terrain_model, random_poses(terrain, worlds, seed)),
    }
    for fam in FAMILIES:
        if terrain.family_columns(fam).size:
            runs[f"terrain/{fam}"] = (terrain_model, random_poses(terrain, worlds, seed, (fam,)))
    sims = {name: make_sim("mujoco", m, worlds, nthread=1) for name, (m, _) in runs.items()}
    res: dict[str, dict] = {}
    for _ in range(2):  # interleave the configurations, keep each one's best
        for name, (_, q) in runs.items():
            r = time_sim(sims[name], q, steps, reset_every=25, repeats=repeats)
            if name not in res or r["us_per_physics_step"] < res[name]["us_per_physics_step"]:
                res[name] = r
    out.update(res)
    out["terrain_over_flat"] = (
        res["terrain"]["us_per_physics_step"] / res["flat"]["us_per_physics_step"]
    )
    return out


def _standing_height() -> float:
    from pgmt import robot

    return robot.DEFAULT_ROOT_HEIGHT + 0.01


def bench_mjwarp(
    terrain: Terrain,
    worlds: int,
    steps: int,
    seed: int,
    scenes: tuple[str, ...] = ("flat", "terrain"),
    device: str = "cpu",
) -> dict:
    """mujoco-warp on ``device``: the first step (kernel compile, unless warp's kernel cache
    already holds them) and physics steps/s after it, best of 3 interleaved rounds."""
    from pgmt import robot
    from pgmt.sim import build_scene, make_sim

    dev = torch.device(device)
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)
    target = torch.tensor(list(robot.DEFAULT_JOINT_POS), dtype=torch.float32, device=dev)
    target = target.expand(worlds, -1)
    ids = torch.arange(worlds, device=dev)
    qvel = torch.zeros(worlds, 6 + robot.NUM_JOINTS, device=dev)
    flat_q = random_poses(terrain, worlds, seed)
    flat_q[:, :2] = 0.0
    flat_q[:, 2] = _standing_height()
    setups = {
        "flat": (None, flat_q.to(dev)),
        "terrain": (terrain, random_poses(terrain, worlds, seed).to(dev)),
    }
    out: dict[str, dict] = {}
    sims = {}
    for name in scenes:
        ground, q = setups[name]
        model = build_scene(ground)
        t0 = time.perf_counter()
        sim = make_sim("mjwarp", model, worlds, device=dev)
        sim.reset(ids, q, qvel)
        sync()
        put_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        sim.step(target)
        sync()
        out[name] = {
            "ngeom": model.ngeom,
            "setup_s": put_s,
            "first_step_s": time.perf_counter() - t0,
        }
        sims[name] = (sim, q)
    for _ in range(3):
        for name, (sim, q) in sims.items():
            sim.reset(ids, q, qvel)
            sync()
            t0 = time.perf_counter()
            for _ in range(steps):
                sim.step(target)
            sync()
            rate = steps * sim.decimation * worlds / (time.perf_counter() - t0)
            out[name]["physics_steps_per_s"] = max(out[name].get("physics_steps_per_s", 0.0), rate)
    return out


def add_arguments(p) -> None:
    p.add_argument("--worlds", type=int, default=32, help="worlds per C MuJoCo run")
    p.add_argument("--steps", type=int, default=100, help="control steps per run")
    p.add_argument("--repeats", type=int, default=3, help="runs per configuration (best kept)")
    p.add_argument("--warp", action="store_true", help="also time mujoco-warp")
    p.add_argument("--warp-worlds", type=int, default=8)
    p.add_argument("--warp-device", default="cpu", help="'cpu' or 'cuda'")
    p.add_argument("--warp-steps", type=int, default=20)
    p.add_argument(
        "--warp-scenes", nargs="+", default=["flat", "terrain"], choices=["flat", "terrain"]
    )
    p.add_argument("--skip-mujoco", action="store_true", help="only the mujoco-warp part")
    p.add_argument("--seed", type=int, default=0)


def run(args) -> int:
    import json

    from pgmt.terrain import TerrainConfig, generate_terrain

    terrain = generate_terrain(TerrainConfig(), args.seed)
    result = {}
    if not args.skip_mujoco:
        result["mujoco"] = bench_mujoco(terrain, args.worlds, args.steps, args.repeats, args.seed)
    if args.warp:
        result[f"mjwarp_{args.warp_device}"] = bench_mjwarp(
            terrain, args.warp_worlds, args.warp_steps, args.seed, tuple(args.warp_scenes),
            args.warp_device,
        )  # fmt: skip
    print(json.dumps(result, indent=1))
    return 0
