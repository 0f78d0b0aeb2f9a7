"""Pictures, mesh export and the CLI."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from pgmt.terrain.families import table_markdown
from pgmt.terrain.preview import terrain_mesh
from terrain_helpers import small_terrain


@pytest.mark.slow
def test_cli_preview_writes_pictures_and_mesh(tmp_path):
    from PIL import Image

    obj = tmp_path / "mesh" / "terrain.obj"
    cmd = [sys.executable, "-m", "pgmt.terrain", "preview", "--out", str(tmp_path), "--mesh", str(obj),
           "--mesh-stride", "8", "--tile-size-m", "6", "--num-cols", "5"]  # fmt: skip
    subprocess.run(cmd, capture_output=True, text=True, check=True)
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == sorted(
        ["terrain_overview.png"]
        + [f"terrain_{f}.png" for f in ("flat", "slopes", "stairs", "boxes", "rough")]
    )
    for p in tmp_path.glob("*.png"):
        img = np.asarray(Image.open(p).convert("L"), dtype=np.float64)
        assert img.shape[0] > 300 and img.shape[1] > 300
        assert img.std() > 10  # not a blank canvas
    import trimesh

    mesh = trimesh.load(obj, force="mesh")
    assert len(mesh.faces) > 1000 and mesh.bounds[1, 2] > 1.0  # stairs and slopes stand up


def test_mesh_is_the_grid():
    t = small_terrain()
    mesh = terrain_mesh(t, stride=4)
    g = t.heights[::4, ::4]
    assert len(mesh.vertices) == g.size and len(mesh.faces) == 2 * (g.shape[0] - 1) * (
        g.shape[1] - 1
    )
    np.testing.assert_allclose(np.sort(mesh.vertices[:, 2]), np.sort(g.ravel()), atol=1e-6)
    assert (mesh.face_normals[:, 2] > 0).all()  # faces point up
    with pytest.raises(ValueError, match="stride"):
        terrain_mesh(t, stride=0)


def test_cli_table_prints_the_code_table():
    out = subprocess.run(
        [sys.executable, "-m", "pgmt.terrain", "table"], capture_output=True, text=True, check=True
    ).stdout
    assert out == table_markdown()


def test_docs_carry_the_code_table():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    docs = [p for p in (root / "docs" / "terrain.md", root / "README.md") if p.exists()]
    assert any(table_markdown() in p.read_text() for p in docs), (
        "regenerate the table: python -m pgmt.terrain table"
    )


@pytest.mark.slow
def test_bench_reports_flat_terrain_and_each_family():
    pytest.importorskip("pgmt.sim")
    from pgmt.bench.terrain import bench_mujoco, random_poses

    t = small_terrain()
    q = random_poses(t, 64, seed=0, families=("stairs",))
    lv, col = t.tile_at(q[:, :2].numpy())
    assert (t.tile_family[lv, col] == 2).all()  # on stairs tiles, standing above the ground
    assert (q[:, 2].numpy() > t.height_at(q[:, :2].numpy()) + 0.7).all()
    r = bench_mujoco(t, worlds=2, steps=2, repeats=1, seed=0)
    for key in (
        "flat",
        "terrain",
        "terrain/flat",
        "terrain/slopes",
        "terrain/stairs",
        "terrain/boxes",
        "terrain/rough",
    ):
        assert r[key]["physics_steps_per_s"] > 0
    ratio = r["terrain"]["us_per_physics_step"] / r["flat"]["us_per_physics_step"]
    assert r["terrain_over_flat"] == pytest.approx(ratio)
    assert r["ngeom_terrain"] > r["ngeom_flat"]
