"""Two policies on the same matched episodes, episode by episode: ``python -m pgmt.eval.compare
A.json B.json [--by family|level|motion_group]``.

The protocol gives every policy the same episodes (`pgmt.eval.protocol`), so two results can be
compared pairwise rather than by their overlapping intervals: per group, how many episodes both
complete, only A, only B, and the exact McNemar p-value of the discordant pairs (two-sided:
under "A and B are equally good" each discordant episode is a fair coin). Episode i does not
depend on ``eval.episodes_per_cell``, so results of different sizes compare on their common
first episodes; results whose episodes differ there are refused.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from pgmt.eval.failures import GROUP_COLUMNS, group_masks

SPEC_COLUMNS = ("index", "family", "level", "clip")
"""the episode columns that say which episode it is (the same for every policy)"""
OPTIONAL_SPEC_COLUMNS = ("start_frame",)
"""compared where both results have them (older results lack them)"""


def mcnemar_exact_p(only_a: int, only_b: int) -> float:
    """Two-sided exact McNemar p-value: P(a split at least as uneven as ``only_a : only_b``)
    when each of the ``only_a + only_b`` discordant episodes goes either way with chance 1/2."""
    if only_a < 0 or only_b < 0:
        raise ValueError(f"discordant counts must be >= 0, got {only_a} and {only_b}")
    n, k = only_a + only_b, min(only_a, only_b)
    if n == 0 or 2 * k == n:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2**n
    return min(1.0, 2.0 * tail)


def common_episodes(a: dict, b: dict) -> int:
    """How many first episodes the results ``a`` and ``b`` share; ValueError naming the first
    episode and column where they differ (results of other protocols)."""
    ea, eb = a["episodes"], b["episodes"]
    n = min(len(ea["completed"]), len(eb["completed"]))
    for col in SPEC_COLUMNS + OPTIONAL_SPEC_COLUMNS:
        if col not in ea or col not in eb:
            if col in OPTIONAL_SPEC_COLUMNS:
                continue
            raise ValueError(f"a result has no episode column {col!r}: evaluate it again")
        for i, (x, y) in enumerate(zip(ea[col][:n], eb[col][:n], strict=True)):
            if x != y:
                raise ValueError(
                    f"episode {i} differs in {col} ({x!r} against {y!r}): the results are of "
                    "other protocols (motion set, seed, families or levels); evaluate both "
                    "with the same protocol"
                )
    return n


def paired_rows(a: dict, b: dict, by: str | None = None) -> list[dict]:
    """``[{"group", "episodes", "a", "b", "both", "only_a", "only_b", "p"}]`` over the common
    episodes of ``a`` and ``b`` (`common_episodes`): all of them, then one row per value of
    the episode column ``by``; ``a`` / ``b``: completed episodes of each."""
    n = common_episodes(a, b)
    ca = np.asarray(a["episodes"]["completed"][:n], dtype=bool)
    cb = np.asarray(b["episodes"]["completed"][:n], dtype=bool)
    rows = []
    for name, mask in group_masks(a["episodes"], by, n):
        only_a, only_b = int((ca & ~cb & mask).sum()), int((cb & ~ca & mask).sum())
        rows.append({"group": name, "episodes": int(mask.sum()), "a": int((ca & mask).sum()),
                     "b": int((cb & mask).sum()), "both": int((ca & cb & mask).sum()),
                     "only_a": only_a, "only_b": only_b,
                     "p": mcnemar_exact_p(only_a, only_b)})  # fmt: skip
    return rows


def format_rows(rows: list[dict], by: str | None) -> str:
    lines = [f"| {by or 'group'} | episodes | A completed | B completed | B - A | both "
             "| only A | only B | McNemar p |", "|---" * 9 + "|"]  # fmt: skip
    for r in rows:
        n = r["episodes"]
        diff = 100.0 * (r["b"] - r["a"]) / n if n else math.nan
        lines.append(
            f"| {r['group']} | {n} | {r['a']} ({100.0 * r['a'] / n:.1f}%) "
            f"| {r['b']} ({100.0 * r['b'] / n:.1f}%) | {diff:+.1f} pts | {r['both']} "
            f"| {r['only_a']} | {r['only_b']} | {r['p']:.2g} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from pgmt.eval.recovery import policy_name
    from pgmt.eval.results import ResultFileError, read_result

    p = argparse.ArgumentParser(prog="python -m pgmt.eval.compare",
                                description=__doc__.split("\n\n")[0])  # fmt: skip
    p.add_argument("a", help="eval_result.json of policy A (task=eval)")
    p.add_argument("b", help="eval_result.json of policy B, on the same protocol")
    p.add_argument("--by", choices=GROUP_COLUMNS, default=None,
                   help="also one row per motion group, terrain family or level")  # fmt: skip
    args = p.parse_args(argv)
    try:
        a, b = read_result(args.a), read_result(args.b)
        rows = paired_rows(a, b, args.by)
    except (OSError, ResultFileError, ValueError) as err:
        print(f"pgmt.eval.compare: {err}", file=sys.stderr)
        return 2
    print(f"A: {policy_name(a)} ({a['row']}), B: {policy_name(b)} ({b['row']}); "
          f"{rows[0]['episodes']} common episodes")  # fmt: skip
    print(format_rows(rows, args.by))
    return 0


if __name__ == "__main__":
    sys.exit(main())
