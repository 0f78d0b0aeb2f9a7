"""Episode statistics computed from collected batches (per reward group)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import torch
from tensordict import TensorDictBase

from pgmt.rl.distributed import is_distributed


class EpisodeTracker:
    """Running per-env returns ``[N, G]`` and lengths ``[N]`` across iterations.

    :meth:`consume` reads one ``[N, T]`` batch and returns the means over the episodes that
    ended inside it (summed over ranks under ``torch.distributed``): ``episode/length_mean``
    (control steps), ``episode/timeout_rate`` (truncated and not terminated) and
    ``episode/return/<group>``. With no finished episode the values are ``None``.
    """

    def __init__(self, num_envs: int, reward_groups: Sequence[str], device: torch.device):
        self.groups = tuple(reward_groups)
        self.returns = torch.zeros(num_envs, len(self.groups), device=device)  # [N, G]
        self.lengths = torch.zeros(num_envs, device=device)  # [N] control steps

    @torch.no_grad()
    def consume(self, data: TensorDictBase) -> dict[str, float | None]:
        reward = data.get(("next", "reward"))  # [N, T, G]
        done = data.get(("next", "done")).squeeze(-1)  # [N, T]
        timeout = data.get(("next", "truncated")).squeeze(-1) & ~data.get(
            ("next", "terminated")
        ).squeeze(-1)
        g = len(self.groups)
        sums = torch.zeros(3 + g, device=reward.device)  # count, length, timeouts, returns[G]
        for t in range(reward.shape[1]):
            self.returns += reward[:, t]
            self.lengths += 1
            d = done[:, t].to(reward.dtype)  # [N]
            sums[0] += d.sum()
            sums[1] += (self.lengths * d).sum()
            sums[2] += (timeout[:, t].to(reward.dtype) * d).sum()
            sums[3:] += (self.returns * d.unsqueeze(-1)).sum(0)
            keep = 1.0 - d
            self.returns *= keep.unsqueeze(-1)
            self.lengths *= keep
        if is_distributed():
            torch.distributed.all_reduce(sums)
        values = sums.tolist()
        count = values[0]
        names = ["episode/length_mean", "episode/timeout_rate"]
        names += [f"episode/return/{name}" for name in self.groups]
        if count == 0:
            return dict.fromkeys(names)
        return {name: v / count for name, v in zip(names, values[1:], strict=True)}

    def state_dict(self) -> dict:
        return {"returns": self.returns.clone(), "lengths": self.lengths.clone()}

    def load_state_dict(self, state: dict) -> None:
        if state["returns"].shape != self.returns.shape:
            raise ValueError(
                f"episode tracker state for {tuple(state['returns'].shape)} envs x groups, "
                f"this run has {tuple(self.returns.shape)}"
            )
        self.returns.copy_(state["returns"])
        self.lengths.copy_(state["lengths"])


COUNT_KEY = "episode/count"
# counts of worlds or episodes: summed over ranks
SUMMED_KEYS = frozenset({"env/nonfinite_worlds", "env/sim_overflow_episodes"})


def combine_rank_stats(per_rank: Sequence[Mapping[str, float]]) -> dict[str, float]:
    """One record from every rank's env ``episode_stats`` (the same keys on each rank).

    With ``episode/count`` among the keys, it is summed, and the other ``episode/*`` figures
    are means over all ranks' episodes: weighted by each rank's count, NaN where no rank
    finished one. Every other figure (per env: curriculum level, recovery share), and the
    ``episode/*`` ones without a count, is the mean over ranks; counts of worlds
    (`SUMMED_KEYS`) are summed.
    """
    keys = list(per_rank[0])
    if any(list(stats) != keys for stats in per_rank):
        raise ValueError(f"ranks report different statistics: {[sorted(s) for s in per_rank]}")
    out = {k: math.fsum(stats[k] for stats in per_rank) / len(per_rank) for k in keys}
    for k in SUMMED_KEYS & set(keys):
        out[k] = math.fsum(stats[k] for stats in per_rank)
    if COUNT_KEY not in keys:
        return out
    counts = [stats[COUNT_KEY] for stats in per_rank]
    total = math.fsum(counts)
    out[COUNT_KEY] = total
    for k in keys:
        if k.startswith("episode/") and k != COUNT_KEY:
            weighted = math.fsum(c * s[k] for c, s in zip(counts, per_rank, strict=True) if c)
            out[k] = weighted / total if total else math.nan
    return out
