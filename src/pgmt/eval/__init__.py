"""Evaluation: matched episode specs, tracking metrics, Wilson intervals and result files.

- `pgmt.eval.protocol`: `episode_specs` (what episode i is, for every policy alike)
- `pgmt.eval.metrics`: per-step errors, `EpisodeMetricsAccumulator`, `summarize`, `breakdowns`
- `pgmt.eval.stats`: `wilson_interval`
- `pgmt.eval.training`: training cost and curves from `metrics.jsonl`
- `pgmt.eval.results`: the result-file schema, writer, reader and `collect`
"""

from pgmt.eval.config import EvalConfig
from pgmt.eval.metrics import EpisodeMetrics, EpisodeMetricsAccumulator, breakdowns, summarize
from pgmt.eval.protocol import EpisodeSpecs, episode_specs
from pgmt.eval.results import (
    SCHEMA_VERSION,
    ResultFileError,
    build_result,
    collect,
    concat_episode_metrics,
    read_result,
    read_results,
    write_result,
)
from pgmt.eval.stats import wilson_interval

__all__ = [
    "SCHEMA_VERSION",
    "EpisodeMetrics",
    "EpisodeMetricsAccumulator",
    "EpisodeSpecs",
    "EvalConfig",
    "ResultFileError",
    "breakdowns",
    "build_result",
    "collect",
    "concat_episode_metrics",
    "episode_specs",
    "read_result",
    "read_results",
    "summarize",
    "wilson_interval",
    "write_result",
]
