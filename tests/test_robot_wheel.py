"""A built wheel carries the G1 model as pgmt/assets and pgmt.robot finds it there."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
_OFFLINE_HINTS = ("Failed to establish a new connection", "No matching distribution found")


@pytest.mark.slow
def test_wheel_contains_assets_and_finds_them(tmp_path):
    wheel_dir = tmp_path / "wheel"
    # pip fetches the build backend (hatchling) from the package index for an isolated build.
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(REPO_ROOT), "--no-deps", "-w", str(wheel_dir)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    if build.returncode != 0 and any(h in build.stdout + build.stderr for h in _OFFLINE_HINTS):
        pytest.skip("building a wheel needs the package index for hatchling (offline here)")
    assert build.returncode == 0, build.stdout + build.stderr
    (wheel,) = wheel_dir.glob("pgmt-*.whl")

    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        assert "pgmt/assets/g1/g1.xml" in names
        assert "pgmt/robot/g1.py" in names
        assert zf.read("pgmt/assets/g1/g1.xml") == (REPO_ROOT / "assets/g1/g1.xml").read_bytes()
        site = tmp_path / "site"
        zf.extractall(site)

    # Import pgmt from the unpacked wheel (ahead of the editable install) and load the model.
    probe = (
        "import pgmt.robot as r; p = r.g1_mjcf_path(); m = r.load_g1_model(); "
        "print(p); print(m.nbody)"
    )
    env = {**os.environ, "PYTHONPATH": str(site)}
    run = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, cwd=tmp_path, env=env
    )
    assert run.returncode == 0, run.stderr
    path_line, nbody_line = run.stdout.split()
    assert Path(path_line) == site / "pgmt" / "assets" / "g1" / "g1.xml"
    assert int(nbody_line) == 31
