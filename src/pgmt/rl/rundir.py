"""A run folder that describes itself: resolved config, git state, seeds."""

from __future__ import annotations

import json
import subprocess
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

CONFIG_FILE = "config.yaml"
GIT_FILE = "git.json"
GIT_DIFF_FILE = "git.diff"
SEEDS_FILE = "seeds.json"


def _git(args: list[str], cwd: Path) -> tuple[str | None, str | None]:
    """(stdout, None) on success, (None, reason) when git or the repository is missing."""
    try:
        out = subprocess.run(
            ["git", *args], cwd=cwd, capture_output=True, text=True, timeout=30, check=False
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        return None, str(exc)
    if out.returncode != 0:
        return None, out.stderr.strip() or f"git {' '.join(args)} exited {out.returncode}"
    return out.stdout, None


def git_info(
    repo_dir: str | Path | None = None, exclude: str | Path | None = None
) -> tuple[dict[str, Any], str]:
    """Commit, dirty flag, status and diff against HEAD of the repository holding ``repo_dir``.

    ``repo_dir`` defaults to this source file's folder (the pgmt checkout). ``exclude``: a
    folder left out of the status and diff where it lies inside the repository (a tracked run
    folder, which would otherwise record its own outputs, and a diff of them, every resume).
    Without git or a commit, the fields are ``None`` and ``error`` says why.
    """
    cwd = Path(repo_dir) if repo_dir is not None else Path(__file__).resolve().parent
    commit, error = _git(["rev-parse", "HEAD"], cwd)
    top, _ = _git(["rev-parse", "--show-toplevel"], cwd)
    paths: list[str] = []
    if top is not None:
        cwd = Path(top.strip()).resolve()
        if exclude is not None and (folder := Path(exclude).resolve()).is_relative_to(cwd):
            paths = ["--", ".", f":(exclude){folder.relative_to(cwd).as_posix()}"]
    status, status_error = _git(["status", "--porcelain", *paths], cwd)
    diff = ""
    if commit is not None:
        diff = _git(["diff", "HEAD", *paths], cwd)[0] or ""
    info = {
        "commit": commit.strip() if commit else None,
        "dirty": bool(status.strip()) if status is not None else None,
        "status": status.splitlines() if status else [],
        "error": error or status_error,
    }
    return info, diff


def write_run_info(
    run_dir: str | Path,
    config: Mapping[str, Any],
    seed: int,
    world_size: int = 1,
    repo_dir: str | Path | None = None,
) -> Path:
    """Write ``config.yaml``, ``git.json``, ``git.diff`` and ``seeds.json`` into ``run_dir``
    (the git state of the code, without ``run_dir``'s own files).

    ``config`` is the resolved config as plain containers (e.g.
    ``OmegaConf.to_container(cfg, resolve=True)``). Rank r of a distributed run uses
    seed + r; the file lists them. Returns the run folder.
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    with open(run_dir / CONFIG_FILE, "w") as f:
        yaml.safe_dump(_plain(config), f, sort_keys=False)
    info, diff = git_info(repo_dir, exclude=run_dir)  # the run's own files left out
    (run_dir / GIT_FILE).write_text(json.dumps(info, indent=2) + "\n")
    (run_dir / GIT_DIFF_FILE).write_text(diff)
    seeds = {
        "seed": seed,
        "world_size": world_size,
        "rank_seeds": [seed + r for r in range(world_size)],
    }
    (run_dir / SEEDS_FILE).write_text(json.dumps(seeds, indent=2) + "\n")
    return run_dir


def _plain(value: Any) -> Any:
    """Containers of str/number/bool/None only (tuples become lists, other objects str)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return str(value)
