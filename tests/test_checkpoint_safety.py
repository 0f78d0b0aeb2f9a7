"""Checkpoints cannot run code: every load path refuses a crafted file and runs nothing."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from pgmt.rl.checkpoint import (
    CorruptCheckpointError,
    UnsafeCheckpointError,
    load_checkpoint,
    rng_state,
    save_checkpoint,
    set_rng_state,
)
from pgmt.runconfig import conf_dir, parse
from pgmt.stages import run

REPO = Path(__file__).resolve().parents[1]
COMMITTED = sorted((REPO / "benchmarks" / "runs").glob("*/checkpoints/*.pt"))


class _Payload:
    """Unpickling this creates ``marker``: what a crafted checkpoint would do instead."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _crafted(path: Path, marker: Path) -> Path:
    """A file shaped like a pgmt checkpoint (format, stage, config) carrying the payload."""
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"format": 1, "stage": "pretrain", "config": {}, "model": _Payload(marker)}, path)
    return path


def _compose(overrides: list[str]):
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose(config_name="config", overrides=overrides)
    return parse(OmegaConf.to_container(cfg, resolve=False))


def test_the_payload_runs_under_a_plain_load(tmp_path):
    """The crafted file is real: an unrestricted ``torch.load`` executes it."""
    marker = tmp_path / "ran"
    path = _crafted(tmp_path / "evil.pt", marker)
    torch.load(path, weights_only=False)
    assert marker.exists()


def test_load_checkpoint_refuses_it_and_says_why(tmp_path):
    marker = tmp_path / "ran"
    path = _crafted(tmp_path / "evil.pt", marker)
    with pytest.raises(UnsafeCheckpointError, match="nothing in it was run.*not written by pgmt"):
        load_checkpoint(path)
    assert not marker.exists()


@pytest.mark.slow
@pytest.mark.parametrize("route", ["eval", "resume", "pretrain_checkpoint", "auto_resume"])
def test_every_run_path_refuses_a_crafted_checkpoint(route, tmp_path):
    """``task=eval checkpoint=``, ``checkpoint=`` (resume), ``pretrain_checkpoint=`` and a file
    dropped into a run folder's ``checkpoints/`` (auto-resume)."""
    marker = tmp_path / "ran"
    run_dir = tmp_path / "run"
    evil = _crafted(tmp_path / "evil.pt", marker)
    base = ["train=smoke", f"cache_dir={tmp_path / 'cache'}", f"results_dir={tmp_path / 'res'}"]
    overrides = {
        "eval": [*base, "task=eval", f"checkpoint={evil}"],
        "resume": [*base, f"checkpoint={evil}"],
        "pretrain_checkpoint": [*base, "+ablation=ours", f"pretrain_checkpoint={evil}"],
        "auto_resume": base,
    }[route]
    if route == "auto_resume":
        _crafted(run_dir / "checkpoints" / "iter_9999999.pt", marker)
    with pytest.raises(UnsafeCheckpointError, match="nothing in it was run"):
        run(_compose(overrides), run_dir)
    assert not marker.exists()


def test_a_truncated_checkpoint_is_a_clear_error(tmp_path):
    path = save_checkpoint(tmp_path / "ok.pt", {"stage": "pretrain", "x": torch.ones(1000)})
    data = path.read_bytes()
    (tmp_path / "cut.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CorruptCheckpointError, match="truncated"):
        load_checkpoint(tmp_path / "cut.pt")


def test_rng_states_are_tensors_and_restore_exactly(tmp_path):
    """New checkpoints need nothing beyond weights_only's allowlist (no numpy objects)."""
    np.random.seed(7)
    np.random.normal()  # a cached Gaussian in the state too
    state = rng_state()
    path = save_checkpoint(tmp_path / "rng.pt", {"rng": state})
    assert torch.serialization.get_unsafe_globals_in_checkpoint(path) == []
    expected = np.random.random(5)
    np.random.seed(0)
    set_rng_state(load_checkpoint(path)["rng"])
    np.testing.assert_array_equal(np.random.random(5), expected)


@pytest.mark.skipif(not COMMITTED, reason="no committed checkpoints in this checkout")
@pytest.mark.parametrize("path", COMMITTED, ids=lambda p: p.parent.parent.name)
def test_committed_checkpoints_load_weights_only(path):
    """Checkpoints written before the RNG change (numpy state arrays) still load, and their
    numpy state still restores."""
    state = load_checkpoint(path)
    assert state["stage"] in ("pretrain", "inject") and state["iteration"] > 0
    set_rng_state(state["ranks"][0]["rng"])
