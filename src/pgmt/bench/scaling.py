"""``python -m pgmt.bench scaling RUN [RUN ...]``: data-parallel scaling from training runs.

Reads each run folder's ``metrics.jsonl``, ``seeds.json`` (world size) and ``config.yaml``
(``num_envs``: envs per rank) and prints one table: GPUs, envs per GPU, the median seconds per
iteration and env-steps/s (all ranks, and per GPU), the scaling efficiency (env-steps/s per GPU
over that of the run with the fewest GPUs; 1.0 is perfect), the peak GPU memory of the fullest
rank, and the largest difference between ranks of any parameter (``dist/param_spread``: 0 when
they stayed identical; "-" for one GPU). Runs must have the same envs per GPU. The first
``--warmup`` iterations of each run (compilation, graph capture) are left out of the medians.

    torchrun --nproc_per_node=1 -m pgmt.run device=cuda trainer.time_budget_s=300 \\
        hydra.run.dir=runs/ddp1
    torchrun --nproc_per_node=4 -m pgmt.run device=cuda trainer.time_budget_s=300 \\
        hydra.run.dir=runs/ddp4
    python -m pgmt.bench scaling runs/ddp1 runs/ddp4 --out scaling.md
"""

from __future__ import annotations

import argparse
import statistics
from dataclasses import dataclass
from pathlib import Path

import yaml

from pgmt.rl.curves import drop_repeated, metrics_path, run_world_size
from pgmt.rl.logger import read_metrics
from pgmt.rl.rundir import CONFIG_FILE

SPREAD_KEY = "dist/param_spread"


@dataclass(frozen=True)
class RunScaling:
    """One run's figures (medians over the iterations after the warm-up)."""

    name: str
    gpus: int
    envs_per_gpu: int
    iterations: int
    s_per_iteration: float
    env_steps_per_s: float
    peak_gpu_mem_gib: float
    param_spread: float | None
    """Largest difference between ranks over the run; None when it has one rank."""

    @property
    def env_steps_per_s_per_gpu(self) -> float:
        return self.env_steps_per_s / self.gpus


def read_run(run_dir: str | Path, warmup: int = 5) -> RunScaling:
    """The scaling figures of the run folder ``run_dir``."""
    run_dir = Path(run_dir)
    config_path = run_dir / CONFIG_FILE
    if not config_path.is_file():
        raise FileNotFoundError(f"no {CONFIG_FILE} in {run_dir}: pass a pgmt.run run folder")
    envs = yaml.safe_load(config_path.read_text()).get("num_envs")
    if not isinstance(envs, int) or envs <= 0:
        raise ValueError(f"{config_path}: num_envs={envs!r} is not a positive integer")
    records = drop_repeated(read_metrics(metrics_path(run_dir)))[warmup:]
    if not records:
        raise ValueError(
            f"{run_dir}: no iterations after the first {warmup} (the warm-up): train longer "
            "or pass a smaller --warmup"
        )
    gpus = run_world_size(run_dir)
    spreads = [r[SPREAD_KEY] for r in records if r.get(SPREAD_KEY) is not None]
    if gpus > 1 and not spreads:
        raise ValueError(f"{run_dir}: {gpus} ranks but no {SPREAD_KEY!r} in its metrics")
    return RunScaling(
        name=str(run_dir),
        gpus=gpus,
        envs_per_gpu=envs,
        iterations=len(records),
        s_per_iteration=statistics.median(r["perf/s_per_iteration"] for r in records),
        env_steps_per_s=statistics.median(r["perf/env_steps_per_s"] for r in records),
        peak_gpu_mem_gib=max(r.get("perf/peak_gpu_mem_gib", 0.0) for r in records),
        param_spread=max(spreads) if gpus > 1 else None,
    )


def scaling_table(runs: list[RunScaling]) -> str:
    """Markdown table of ``runs`` (fewest GPUs first); efficiency against the first."""
    if not runs:
        raise ValueError("no runs: pass at least one run folder")
    envs = {r.envs_per_gpu for r in runs}
    if len(envs) > 1:
        raise ValueError(
            f"runs have different envs per GPU {sorted(envs)}: scaling compares runs with "
            "the same num_envs per rank"
        )
    runs = sorted(runs, key=lambda r: r.gpus)
    base = runs[0].env_steps_per_s_per_gpu
    lines = [
        "| run | GPUs | envs/GPU | iterations | s/iter | env-steps/s | env-steps/s per GPU "
        "| scaling efficiency | peak GPU mem per GPU (GiB) | param spread across ranks |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        spread = "-" if r.param_spread is None else f"{r.param_spread:.3g}"
        lines.append(
            f"| {r.name} | {r.gpus} | {r.envs_per_gpu} | {r.iterations} "
            f"| {r.s_per_iteration:.3f} | {r.env_steps_per_s:,.0f} "
            f"| {r.env_steps_per_s_per_gpu:,.0f} | {r.env_steps_per_s_per_gpu / base:.3f} "
            f"| {r.peak_gpu_mem_gib:.2f} | {spread} |"
        )
    return "\n".join(lines) + "\n"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", nargs="+", help="run folders of pgmt.run (one per GPU count)")
    parser.add_argument(
        "--warmup", type=int, default=5, help="first iterations of each run left out"
    )
    parser.add_argument("--out", type=Path, help="also write the table to this file")


def run(args: argparse.Namespace) -> int:
    if args.warmup < 0:
        raise SystemExit(f"--warmup={args.warmup} must be >= 0")
    table = scaling_table([read_run(path, args.warmup) for path in args.runs])
    print(table, end="")
    if args.out is not None:
        args.out.write_text(table)
    return 0
