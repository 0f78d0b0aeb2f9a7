"""Synthetic result files for the eval/paper tests (fixed seeds, small protocols).

Episodes come from the real `episode_specs`; outcomes are random with a success probability
that falls with the terrain level, so every breakdown has something to show.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pgmt.eval.metrics import EpisodeMetrics
from pgmt.eval.protocol import episode_specs
from pgmt.eval.results import build_result, collect, write_result

FAMILIES = ("flat", "slopes", "stairs", "boxes", "rough")
LEVELS = tuple(range(10))
CLIP_GROUPS = ("locomotion", "locomotion", "upper_body", "dynamic", "ground", "dynamic")
CLIP_NAMES = tuple(f"clip_{i}" for i in range(len(CLIP_GROUPS)))
HORIZON_STEPS = 50
HORIZON_S = 1.0
SEED = 7
EPC = 8


def synthetic_metrics(
    num: int, skill: float, rng: np.random.Generator, level: np.ndarray
) -> EpisodeMetrics:
    p_success = np.clip(skill - 0.05 * level, 0.02, 0.98)
    completed = rng.random(num) < p_success
    length = np.where(completed, HORIZON_STEPS, rng.integers(1, HORIZON_STEPS, num))
    tp = rng.integers(0, 2 * HORIZON_STEPS, num)
    return EpisodeMetrics(
        length_steps=length.astype(np.int64),
        terminated_early=~completed,
        completed=completed,
        body_pos_err_m=rng.uniform(0.02, 0.2, num),
        body_ori_err_deg=rng.uniform(5, 40, num),
        joint_rmse_rad=rng.uniform(0.1, 0.4, num),
        contact_tp=tp.astype(np.int64),
        contact_fp=rng.integers(0, 20, num).astype(np.int64),
        contact_fn=rng.integers(0, 20, num).astype(np.int64),
        nonflat_share=rng.uniform(0, 1, num),
        ref_nonflat_share=rng.uniform(0, 1, num),
        recovery_s=np.full(num, np.nan),
        ended_by=np.stack([~completed & (length % 2 == 0), ~completed & (length % 2 == 1),
                           np.zeros(num, bool), np.zeros(num, bool)], -1),  # fmt: skip
        sim_overflow=rng.random(num) < 0.05,
    )


def make_result(row: str, skill: float, seed: int, epc: int = EPC) -> dict:
    specs = episode_specs(SEED, epc, FAMILIES, LEVELS, CLIP_GROUPS)
    rng = np.random.default_rng(seed)
    metrics = synthetic_metrics(len(specs), skill, rng, specs.level)
    config = {"env": {"num_envs": 4096}, "rl": {"world_size": 2}, "ablation": row}
    return build_result(
        row,
        f"/runs/{row}/model.pt",
        config,
        specs,
        metrics,
        CLIP_NAMES,
        SEED,
        epc,
        HORIZON_S,
        HORIZON_STEPS,
    )


def write_metrics_jsonl(path: Path, n1: int, n2: int, final_len: float, seed: int) -> list[dict]:
    """Stage-1 then stage-2 rows as `pgmt.rl.trainer` logs them (``"stage1"``, iterations
    from 1); stage 2 restarts its iteration count."""
    rng = np.random.default_rng(seed)
    rows = []
    for stage, n in ((1, n1), (2, n2)):
        for i in range(n):
            frac = i / max(1, n - 1)
            length = (50 + 300 * frac if stage == 1 else 20 + (final_len - 20) * frac) + rng.normal(
                0, 10
            )
            rows.append(
                {
                    "iteration": i + 1,
                    "stage": f"stage{stage}",
                    "env_steps": 24 * 4096 * i,
                    "episode/length_mean": float(length),
                    "episode/timeout_rate": float(
                        np.clip(length / 500 + rng.normal(0, 0.03), 0, 1)
                    ),
                    "perf/s_per_iteration": float(
                        2.0 * stage + (5.0 if i == 0 else 0.0) + 0.01 * i
                    ),
                    "perf/peak_gpu_mem_gib": float(10.0 * stage + 0.001 * i),
                }
            )
    path.write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    return rows


def write_results_dir(tmp: Path, rows: dict[str, float], epc: int = EPC) -> Path:
    """Evaluate (synthetically) and collect each ``row -> skill`` into ``tmp/results``."""
    results_dir = tmp / "results"
    for j, (row, skill) in enumerate(rows.items()):
        run = tmp / "runs" / row
        run.mkdir(parents=True)
        write_result(make_result(row, skill, seed=100 + j, epc=epc), run / "eval_result.json")
        final = 380.0 if row != "aggregate_critic" else 25.0
        write_metrics_jsonl(run / "metrics.jsonl", 120, 200, final, seed=200 + j)
        collect(run, results_dir)
    return results_dir
