"""What ended the failed episodes of evaluation results: ``python -m pgmt.eval.failures
RESULT.json [RESULT.json ...] [--by motion_group|family|level]``.

One table row per result (and, with ``--by``, per group of it): completed episodes, early
ends, and how many of those each test of `pgmt.envs.terminations.END_REASONS` ended (an
episode where several held at its last step counts for each). The counts come from the
episodes' ``ended_by`` column; results written before it existed say so.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from pgmt.envs.terminations import END_REASONS
from pgmt.eval.metrics import ended_by_counts

GROUP_COLUMNS = ("motion_group", "family", "level")
"""the episode columns a table may be split by"""


def group_masks(episodes: dict, by: str | None, count: int) -> list[tuple[str, np.ndarray]]:
    """``[("all", mask), (value, mask), ...]`` over the first ``count`` episodes: all of them,
    then (with ``by``, one of `GROUP_COLUMNS`) one ``[count]`` bool mask per value of that
    column, in order of first appearance."""
    groups = [("all", np.ones(count, dtype=bool))]
    if by is not None:
        values = np.asarray(episodes[by][:count], dtype=object)
        groups += [(str(v), values == v) for v in dict.fromkeys(values.tolist())]
    return groups


def failure_rows(result: dict, by: str | None = None) -> list[dict]:
    """``[{"group", "episodes", "completed", "ended", "by_reason": {reason: count}}]`` of one
    result: the whole of it, then one row per value of the episode column ``by``;
    ValueError where the result has no ``ended_by`` column."""
    ep = result["episodes"]
    if "ended_by" not in ep:
        raise ValueError(f"{result.get('checkpoint', 'this result')} was evaluated before "
                         "results recorded what ended each episode; evaluate it again")  # fmt: skip
    ended = np.asarray([bool(e) for e in ep["ended_by"]])
    completed = np.asarray(ep["completed"], dtype=bool)
    return [{"group": name, "episodes": int(mask.sum()), "completed": int(completed[mask].sum()),
             "ended": int((ended & mask).sum()),
             "by_reason": ended_by_counts(ep["ended_by"], mask)}
            for name, mask in group_masks(ep, by, len(ended))]  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    from pgmt.eval.recovery import policy_name
    from pgmt.eval.results import ResultFileError, read_result

    p = argparse.ArgumentParser(prog="python -m pgmt.eval.failures",
                                description=__doc__.split("\n\n")[0])  # fmt: skip
    p.add_argument("results", nargs="+", help="eval_result.json files of task=eval runs")
    p.add_argument("--by", choices=GROUP_COLUMNS, default=None,
                   help="also one row per motion group, terrain family or level")  # fmt: skip
    args = p.parse_args(argv)
    try:
        tables = [(r, failure_rows(r, args.by)) for r in map(read_result, args.results)]
    except (OSError, ResultFileError, ValueError) as err:
        print(f"pgmt.eval.failures: {err}", file=sys.stderr)
        return 2
    print("| policy (row) | episodes | completed | early ends | "
          + " | ".join(END_REASONS) + " |")  # fmt: skip
    print("|---" * (4 + len(END_REASONS)) + "|")
    for result, rows in tables:
        for row in rows:
            who = f"{policy_name(result)} ({result['row']})"
            if result["protocol"].get("randomization") is False:
                who += ", nominal robot"
            if row["group"] != "all":
                who += f", {args.by} {row['group']}"
            counts = " | ".join(str(row["by_reason"][r]) for r in END_REASONS)
            print(f"| {who} | {row['episodes']} | {row['completed']} | {row['ended']} | "
                  f"{counts} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
