"""The matched evaluation on the card (mujoco-warp, float32) against the CPU (C MuJoCo, float64):
the same episodes are drawn, and what they measure agrees."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
# stage 2: the elevation map, the placed references and the terrain families all on the card
CHECKPOINT = REPO / "benchmarks/runs/stage2/checkpoints/iter_0000532.pt"
OVERRIDES = ["train=smoke", "task=eval", "eval.horizon_s=2.0",
             "eval.episodes_per_cell=4", "eval.batch_size=16", "eval.families=[flat,stairs]",
             "eval.levels=[0,9]", f"checkpoint={CHECKPOINT}"]  # fmt: skip
SPEC_COLUMNS = ("family", "level", "clip", "motion_group", "start_frame")


def evaluate(out_dir: Path, device: str, backend: str) -> dict:
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from pgmt.runconfig import conf_dir, parse
    from pgmt.stages import run

    overrides = [*OVERRIDES, f"device={device}", f"backend={backend}",
                 f"cache_dir={out_dir / 'cache'}"]  # fmt: skip
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = parse(OmegaConf.to_container(compose(config_name="config", overrides=overrides)))
    return json.loads(Path(run(cfg, out_dir / device)["result"]).read_text())


def assert_same_episodes_and_agreement(cpu_result: dict, card_result: dict) -> None:
    cpu, card = cpu_result["episodes"], card_result["episodes"]
    for col in SPEC_COLUMNS:  # the matched-episode guarantee holds across devices
        assert card[col] == cpu[col], col
    assert card["ref_nonflat_share"] == pytest.approx(cpu["ref_nonflat_share"], abs=1e-3)
    # float32 contacts diverge from float64 ones over seconds, so single episodes may differ;
    # a wrong reset, observation or map on the card would move most of them
    same = np.mean(np.equal(cpu["completed"], card["completed"]))
    assert same >= 0.75, (same, cpu["completed"], card["completed"])
    horizon = cpu_result["protocol"]["horizon_steps"]
    gap = abs(np.mean(cpu["length_steps"]) - np.mean(card["length_steps"]))
    assert gap <= 0.2 * horizon, (cpu["length_steps"], card["length_steps"])
    ratio = np.median(card["body_pos_err_m"]) / np.median(cpu["body_pos_err_m"])
    assert 0.5 <= ratio <= 2.0, (cpu["body_pos_err_m"], card["body_pos_err_m"])


@pytest.mark.gpu
@pytest.mark.slow
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_eval_on_the_card_draws_the_cpu_episodes_and_agrees(tmp_path):
    if not CHECKPOINT.is_file():
        pytest.skip(f"{CHECKPOINT} is not in this checkout")
    assert_same_episodes_and_agreement(
        evaluate(tmp_path, "cpu", "mujoco"), evaluate(tmp_path, "cuda", "mjwarp")
    )
