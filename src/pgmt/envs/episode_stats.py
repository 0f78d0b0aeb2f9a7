"""What `TrackingEnv` counts of the episodes that end (lengths, returns, what ended them, the
reward terms per step), and the recovery schedule and terrain curriculum it moves with them."""

from __future__ import annotations

import math

import torch
from torch import Tensor

from pgmt.envs import terminations as tm

END_CAUSES = (*tm.FAILURE_TESTS, "nonfinite", "timeout", "clip_end")
"""what ends an episode, as logged in ``episode/end/<cause>`` (share of the finished episodes;
a tracking failure counts each test that held at its end, so the shares may sum above 1)"""


class EpisodeStatsMixin:
    """`TrackingEnv`'s statistics buffers (``self._stats``), their update when episodes end and
    ``episode_stats()``, the figures the trainer logs."""

    def _zero_stats(self) -> dict[str, Tensor]:
        z = lambda *s: torch.zeros(*s, device=self.device)  # noqa: E731
        return {"count": z(()), "length": z(()), "timeouts": z(()), "failures": z(()),
                "returns": z(len(self.reward_groups)), "starts": z(()), "recovery_starts": z(()),
                "level": z(()), "nonfinite": z(()), "clipped": z(()), "actions": z(()),
                "ends": z(len(tm.FAILURE_TESTS) + 1), "terms": z(len(self.rewards.active_terms)),
                "term_steps": z(()), "overflow": z(())}  # fmt: skip

    def _record_finished(self, done: Tensor, terminated: Tensor, truncated: Tensor) -> None:
        """Statistics, recovery schedule and curriculum of the episodes that end where
        ``done [N]`` (compiled with ``cfg.compile`` on the mask path)."""
        u_tile = None  # the mask path's curriculum uniforms: level reroll, column
        if self.curriculum is not None and self.sync_free:
            u_tile = torch.rand(done.shape[0], 2, generator=self.curriculum.generator,
                                device=self.device)  # fmt: skip
        if self.cfg.compile and self.sync_free:
            self._compiled_part("record")(done, terminated, truncated, u_tile)
        else:
            self._record_from_uniforms(done, terminated, truncated, u_tile)

    def _record_from_uniforms(
        self, done: Tensor, terminated: Tensor, truncated: Tensor, u_tile: Tensor | None
    ) -> None:
        """`_record_finished` given the curriculum's uniforms ``u_tile [N, 2]`` (mask path)."""
        d = done.to(torch.float32)
        s = self._stats
        s["count"] += d.sum()
        s["length"] += (self.step_count.to(torch.float32) * d).sum()
        timeout = truncated & (self.step_count >= self.horizon_steps)
        s["timeouts"] += (timeout & done).sum()
        s["ends"][len(tm.FAILURE_TESTS)] += (truncated & ~timeout & done).sum()  # the clip ended first
        s["failures"] += terminated.sum()
        s["nonfinite"] += (self._nonfinite & done).sum()
        s["overflow"] += (self.sim_overflowed & done).sum()
        s["returns"] += (self.episode_return * d.unsqueeze(-1)).sum(0)
        s["level"] += (self.level.to(torch.float32) * d).sum()
        # recovery schedule: survival = 1 for episodes that ended without a tracking failure
        # (time-out or clip end), else the share of the horizon they lasted
        frac = self.step_count.to(torch.float32) / self.horizon_steps
        self.recovery.update(torch.where(terminated, frac, torch.ones_like(frac)), done)
        trainable = done & (self._spec_episode == 0)  # spec episodes move no curriculum
        # the terrain level rises only for an episode that reached the horizon: a clip that
        # ended first says nothing of the terrain (short clips saturated the levels)
        if self.curriculum is not None:
            if self.sync_free:
                self.curriculum.update(trainable, timeout, terminated, u=u_tile)
            else:
                ids = trainable.nonzero().squeeze(-1)
                if ids.numel():
                    self.curriculum.update(ids, timeout[ids], terminated[ids])

    def episode_stats(self) -> dict[str, float]:
        """Statistics of the episodes finished since the last call (names of docs/interfaces.md)."""
        s = {k: v.detach().to("cpu", copy=True) for k, v in self._stats.items()}
        for v in self._stats.values():
            v.zero_()
        c = float(s["count"])
        out: dict[str, float] = {}
        if c > 0:
            out["episode/length_mean"] = float(s["length"]) / c
            out["episode/timeout_rate"] = float(s["timeouts"]) / c
            out["episode/failure_rate"] = float(s["failures"]) / c
            for g, name in enumerate(self.reward_groups):
                out[f"episode/return/{name}"] = float(s["returns"][g]) / c
        else:  # the same keys either way (distributed ranks average them key by key)
            out["episode/length_mean"] = math.nan
            out["episode/timeout_rate"] = math.nan
            out["episode/failure_rate"] = math.nan
            for name in self.reward_groups:
                out[f"episode/return/{name}"] = math.nan
        t = len(tm.FAILURE_TESTS)  # "ends": each failure test's count, then clip ends
        ends = dict(zip(END_CAUSES, [*s["ends"][:t].tolist(), float(s["nonfinite"]),
                                     float(s["timeouts"]), float(s["ends"][t])], strict=True))  # fmt: skip
        for cause, n in ends.items():
            out[f"episode/end/{cause}"] = n / c if c > 0 else math.nan
        steps = float(s["term_steps"])
        for i, term in enumerate(self.rewards.active_terms):
            out[f"reward/{term}"] = float(s["terms"][i]) / steps if steps else math.nan
        out["episode/count"] = c
        out["env/nonfinite_worlds"] = float(s["nonfinite"])
        # finished episodes whose physics dropped contacts or constraint rows (sim.njmax, ...)
        out["env/sim_overflow_episodes"] = float(s["overflow"])
        actions = float(s["actions"])
        out["env/clipped_action_fraction"] = float(s["clipped"]) / actions if actions else 0.0
        if self.curriculum is not None and hasattr(self.curriculum, "stats"):
            cs = self.curriculum.stats()
            out["curriculum/terrain_level_mean"] = float(
                cs.get("terrain_level_mean", float(self.level.float().mean()))
            )
        else:
            out["curriculum/terrain_level_mean"] = float(self.level.float().mean())
        starts = float(s["starts"])
        out["curriculum/recovery_fraction"] = (
            float(s["recovery_starts"]) / starts if starts else 0.0
        )
        out["curriculum/recovery_probability"] = float(self.recovery.fraction)
        # the schedule's input: the share rises once this passes env.recovery.survival_start
        out["curriculum/recovery_survival"] = float(self.recovery.survival)
        return out
