"""A run folder that describes itself (resolved config, git state, seeds, each resume) and
that one process at a time owns (`RunLock`).

The first start writes ``config.yaml``, ``git.json``, ``git.diff`` and ``seeds.json``; they
are never rewritten. Each resume appends a line to ``resumes.jsonl`` (iteration, time, code,
config changes), and a resume that changes the config also writes the whole new config as
``config.resume-iter_NNNNNNN.yaml``. Every start and resume appends the card it trains on to
``devices.jsonl``.
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import json
import os
import re
import socket
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

CONFIG_FILE = "config.yaml"
GIT_FILE = "git.json"
GIT_DIFF_FILE = "git.diff"
SEEDS_FILE = "seeds.json"
RESUMES_FILE = "resumes.jsonl"
DEVICES_FILE = "devices.jsonl"
LOCK_FILE = ".run.lock"
HYDRA_OVERRIDES_FILE = ".hydra/overrides.yaml"


class RunFolderBusy(RuntimeError):
    """Another process owns the run folder."""


class RunLock:
    """An exclusive lock on a folder for this process (``fcntl.flock`` on ``.run.lock``, so a
    crashed owner releases it). The file names the owner: pid, host, start time, command."""

    def __init__(self, folder: str | Path, purpose: str = "run") -> None:
        self.folder = Path(folder)
        self.purpose = purpose
        self._fd: int | None = None

    def __enter__(self) -> RunLock:
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / LOCK_FILE
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.read(fd, 4096).decode(errors="replace").strip() or "an unknown process"
            os.close(fd)
            raise RunFolderBusy(
                f"{self.folder} is in use by {owner}; wait for that run to end, or give this one "
                "another folder (hydra.run.dir=..., or cache_dir=... for a shared stage 1)"
            ) from None
        owner = (f"pid {os.getpid()} on {socket.gethostname()} since "
                 f"{_dt.datetime.now(_dt.UTC).isoformat(timespec='seconds')} "
                 f"({self.purpose}: {' '.join(sys.argv)[:300]})")  # fmt: skip
        os.ftruncate(fd, 0)
        os.pwrite(fd, owner.encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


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


DIFF_FILE_MAX_BYTES = 256 * 1024
"""Largest diff of one file that ``git.diff`` holds in full: code changes fit, while a data file
the checkout carries (another run's ``metrics.jsonl``, a curve's CSV) would make every run
folder tens of MB."""


def _bounded_diff(diff: str, max_bytes: int = DIFF_FILE_MAX_BYTES) -> str:
    """``diff`` with each file's part longer than ``max_bytes`` cut to its header and a line
    saying how much was left out."""
    parts = re.split(r"(?m)^(?=diff --git )", diff)
    out = []
    for part in parts:
        if len(part.encode()) <= max_bytes:
            out.append(part)
            continue
        header = part.split("\n@@", 1)[0].rstrip("\n")
        out.append(f"{header}\n# pgmt: {len(part.encode()):,} bytes of this file's diff left out "
                   f"(over {max_bytes:,}; git.json's status names the file)\n")  # fmt: skip
    return "".join(out)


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
    if commit is not None:  # -D: a deleted file is named, its old text is not written out
        diff = _bounded_diff(_git(["diff", "-D", "HEAD", *paths], cwd)[0] or "")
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
    write_config(run_dir / CONFIG_FILE, config)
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


def write_config(path: Path, config: Mapping[str, Any]) -> None:
    with open(path, "w") as f:
        yaml.safe_dump(_plain(config), f, sort_keys=False)


def launch_overrides(run_dir: str | Path) -> list[str]:
    """The command-line overrides of the run's latest launch (``.hydra/overrides.yaml``, which
    `python -m pgmt.run` writes); [] where the folder has none (a run built in code)."""
    path = Path(run_dir) / HYDRA_OVERRIDES_FILE
    data = yaml.safe_load(path.read_text()) if path.is_file() else None
    return [str(o) for o in data] if isinstance(data, list) else []


def current_config(run_dir: str | Path) -> tuple[dict[str, Any], str] | None:
    """The config the run trains with now and its file: that of the last resume that changed
    it (``config.resume-iter_N.yaml``, named in ``resumes.jsonl``), else ``config.yaml``;
    None where the folder has neither."""
    run_dir = Path(run_dir)
    name = CONFIG_FILE
    resumes = run_dir / RESUMES_FILE
    if resumes.is_file():
        for line in resumes.read_text().splitlines():
            segment = json.loads(line).get("config") if line.strip() else None
            if segment and (run_dir / segment).is_file():
                name = segment
    path = run_dir / name
    return (yaml.safe_load(path.read_text()), name) if path.is_file() else None


def record_resume(
    run_dir: str | Path,
    iteration: int,
    config: Mapping[str, Any],
    changes: Sequence[tuple[str, Any, Any]],
    repo_dir: str | Path | None = None,
) -> None:
    """Append this resume to ``resumes.jsonl``; with ``changes`` (dotted key, first value, new
    value) also write the new config beside the first one."""
    run_dir = Path(run_dir)
    info, _ = git_info(repo_dir, exclude=run_dir)
    line = {
        "iteration": int(iteration),
        "utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "commit": info["commit"], "dirty": info["dirty"],
        "changes": [{"key": k, "was": _plain(a), "now": _plain(b)} for k, a, b in changes],
    }  # fmt: skip
    if changes:
        name = f"config.resume-iter_{int(iteration):07d}.yaml"
        write_config(run_dir / name, config)
        line["config"] = name
    with open(run_dir / RESUMES_FILE, "a") as f:
        f.write(json.dumps(line) + "\n")


def record_device(run_dir: str | Path, first_iteration: int, device: str, world_size: int) -> None:
    """Append the card (or ``cpu``) that trains the run from ``first_iteration`` on to
    ``devices.jsonl``: one line per start or resume, so a run continued on other machines says
    which iterations each trained (`pgmt.eval.training.training_cost` reads it)."""
    line = {"from_iteration": int(first_iteration), "device": device,
            "world_size": int(world_size),
            "utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")}  # fmt: skip
    with open(Path(run_dir) / DEVICES_FILE, "a") as f:
        f.write(json.dumps(line) + "\n")


def read_devices(run_dir: str | Path) -> list[dict] | None:
    """The lines of ``devices.jsonl`` (None: the run predates it)."""
    path = Path(run_dir) / DEVICES_FILE
    if not path.is_file():
        return None
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _plain(value: Any) -> Any:
    """Containers of str/number/bool/None only (tuples become lists, other objects str)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return str(value)
