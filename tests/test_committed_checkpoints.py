"""The committed checkpoints still load and evaluate to the numbers pinned in
``tests/data/committed_eval_pins.json``: a guard for refactors that must not change what any
run computes. A change that is meant to move these numbers (a new evaluation rule, a new
observation) regenerates the file on purpose: ``python tests/test_committed_checkpoints.py``,
and the commit says why."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PINS = Path(__file__).parent / "data" / "committed_eval_pins.json"
CHECKPOINTS = {
    "stage1": "benchmarks/runs/stage1/checkpoints/iter_0003077.pt",
    "stage2": "benchmarks/runs/stage2/checkpoints/iter_0000532.pt",
    "stage2_warm_lr": "benchmarks/runs/stage2_warm_lr/checkpoints/iter_0000372.pt",
}
# a tiny protocol on the built-in clips: 2 families x 2 levels x 2 episodes of 1 s
OVERRIDES = ["train=smoke", "task=eval", "eval.horizon_s=1.0", "eval.episodes_per_cell=2",
             "eval.batch_size=8", "eval.families=[flat,stairs]", "eval.levels=[0,9]"]  # fmt: skip
COLUMNS = ("length_steps", "completed", "body_pos_err_m", "body_ori_err_deg", "joint_rmse_rad",
           "contact_tp", "contact_fp", "contact_fn")  # fmt: skip


def evaluate(name: str, out_dir: Path) -> dict:
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from pgmt.runconfig import conf_dir, parse
    from pgmt.stages import run

    overrides = [*OVERRIDES, f"checkpoint={REPO / CHECKPOINTS[name]}",
                 f"cache_dir={out_dir / 'cache'}"]  # fmt: skip
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = parse(OmegaConf.to_container(compose(config_name="config", overrides=overrides)))
    result = json.loads(Path(run(cfg, out_dir / name)["result"]).read_text())
    return {c: result["episodes"][c] for c in COLUMNS}


@pytest.mark.slow
@pytest.mark.skipif(not PINS.is_file(), reason="no pinned evaluations")
@pytest.mark.parametrize("name", sorted(CHECKPOINTS))
def test_committed_checkpoint_evaluates_as_pinned(name, tmp_path):
    if not (REPO / CHECKPOINTS[name]).is_file():
        pytest.skip(f"{CHECKPOINTS[name]} is not in this checkout")
    pinned = json.loads(PINS.read_text())[name]
    got = evaluate(name, tmp_path)
    for col in COLUMNS:
        if isinstance(pinned[col][0], float):
            assert got[col] == pytest.approx(pinned[col], rel=1e-4, abs=1e-6), col
        else:
            assert got[col] == pinned[col], col


if __name__ == "__main__":  # regenerate the pins (on purpose: see the module docstring)
    import tempfile

    out = {n: evaluate(n, Path(tempfile.mkdtemp())) for n in sorted(CHECKPOINTS)}
    PINS.parent.mkdir(exist_ok=True)
    PINS.write_text(json.dumps(out, indent=1) + "\n")
    print(f"pinned {len(out)} evaluations in {PINS}", file=sys.stderr)
