"""Judging whether two runs of one env rollout agree where physics lets them (the CUDA-graph
step against the eager step, `test_envs_gpu`), with a per-step profile of every gap.

mujoco-warp's contact solver is not bitwise reproducible (atomic accumulation), and falling
robots under random actions amplify the differences, so two runs of one rollout drift apart
by an amount that varies from run to run. Three things do not drift, and are held tightly:

- the first two steps (the graphed env's eager first step and its first replay), before any
  drift has had time to grow;
- the state an env restarts from when both runs reset it (drawn from its episode spec only),
  and the observations of that state that carry nothing from before the reset;
- which values are finite.

Everywhere else the median env may drift by 1% of each field's range beyond twice the eager
pair's median gap. The worlds are independent, so chaos grows in one env at a time, by an
amount no bound on the worst env holds run to run: on an H200 (session 11) the worst of 64
envs drifted by 2% of the range where the eager pair's worst drifted by 0.4%. A capture bug is
the same graph in every env: it shows up on the first replay, at the first reset, or in the
median env, by far more.

A rollout is a dict of ``[T, N, ...]`` tensors: ``done`` (bool), ``state`` (the sim's qpos and
qvel after each step and its resets, ``[T, N, S]``) and one entry per compared field.
"""

from __future__ import annotations

import torch
from torch import Tensor

TIGHT_STEPS = 2  # steps 0 and 1: the graphed env's eager first step and its first replay
TIGHT_REL = 1e-4  # of a field's range, beyond twice the eager pair's gap, where nothing drifts
RESET_STATE_ABS = 1e-5  # restart states: the same float32 ops on the same spec
DRIFT_REL = 1e-2  # of a field's range, beyond twice the eager pair's gap: the median env
RESET_FIELDS = ("proprio", "history", "reference")  # nothing in them from before a reset


def _gap(a: Tensor, b: Tensor) -> Tensor:
    """``[T, N]`` largest absolute difference per env-step over the finite entries."""
    both = torch.isfinite(a) & torch.isfinite(b)
    diff = torch.where(both, (a - b).abs(), torch.zeros_like(a))
    return diff.reshape(*a.shape[:2], -1).amax(-1)


def _profile(gap: Tensor) -> str:
    """The per-step maximum of ``gap [T, N]`` (or ``[T, 1]``), as one line."""
    return " ".join(f"{v:.1e}" for v in gap.amax(1).tolist())


def _range(x: Tensor) -> float:
    return float(x[torch.isfinite(x)].abs().max().clamp_min(1.0))


def rollout_disagreements(
    eager: dict[str, Tensor], eager2: dict[str, Tensor], other: dict[str, Tensor],
    fields: tuple[str, ...],
) -> list[str]:  # fmt: skip
    """Where ``other`` departs from ``eager`` by more than the rules above allow (``eager2``,
    a second eager run, calibrates the drift); empty when they agree. Each entry names the
    rule, the field and the worst gap, with the per-step profiles of both gaps."""
    out = []
    both_reset = eager["done"] & other["done"]
    if eager2["done"].equal(eager["done"]) and not other["done"].equal(eager["done"]):
        flips = (other["done"] != eager["done"]).float()
        out.append(f"done differs where the two eager runs agree (steps: {_profile(flips)})")
    state_gap = _gap(other["state"], eager["state"])
    worst = float(state_gap[both_reset].max()) if bool(both_reset.any()) else 0.0
    if worst > RESET_STATE_ABS:
        at_resets = torch.where(both_reset, state_gap, torch.zeros_like(state_gap))
        out.append(f"state after a reset both runs made: {worst:.2e} > {RESET_STATE_ABS:.0e} "
                   f"(steps: {_profile(at_resets)})")  # fmt: skip
    for name in fields:
        x, x2, y = eager[name], eager2[name], other[name]
        if not torch.isfinite(y).equal(torch.isfinite(x)):
            out.append(f"{name}: finite entries differ")
        noise, drift, scale = _gap(x2, x), _gap(y, x), _range(x)
        drift_mid, noise_mid = drift.median(1, True).values, noise.median(1, True).values
        profiles = (f"\n  {name} other-eager: {_profile(drift)}"
                    f"\n  {name} eager-eager: {_profile(noise)}"
                    f"\n  {name} other-eager, median env: {_profile(drift_mid)}"
                    f"\n  {name} eager-eager, median env: {_profile(noise_mid)}")  # fmt: skip
        rules = [(f"steps < {TIGHT_STEPS}", drift[:TIGHT_STEPS], noise[:TIGHT_STEPS], TIGHT_REL),
                 ("median env", drift_mid, noise_mid, DRIFT_REL)]  # fmt: skip
        if name in RESET_FIELDS and bool(both_reset.any()):
            rules.append(("after a reset both runs made", drift[both_reset], noise[both_reset],
                          TIGHT_REL))  # fmt: skip
        for rule, d, n, rel in rules:
            excess = float(d.max() - 2 * n.max())
            if excess > rel * scale:
                out.append(f"{name}, {rule}: {excess:.2e} beyond twice the eager gap, more than "
                           f"{rel:.0e} x range {scale:.3g}{profiles}")  # fmt: skip
    if out:
        noise = _gap(eager2["state"], eager["state"])
        out.append(f"state other-eager: {_profile(state_gap)}\n"
                   f"state eager-eager: {_profile(noise)}")  # fmt: skip
    return out


def rollout_summary(
    eager: dict[str, Tensor], eager2: dict[str, Tensor], other: dict[str, Tensor],
    fields: tuple[str, ...],
) -> str:  # fmt: skip
    """One line per field and the state: the worst gap of ``other`` and of ``eager2`` from
    ``eager``, and the step of each (for the record, where the rules pass)."""
    lines = []
    for name in ("state", *fields):
        drift, noise = _gap(other[name], eager[name]), _gap(eager2[name], eager[name])
        d, n = drift.amax(1), noise.amax(1)
        lines.append(f"{name}: other-eager {float(d.max()):.1e} at step {int(d.argmax())}, "
                     f"eager-eager {float(n.max()):.1e} at step {int(n.argmax())}")  # fmt: skip
    return "\n".join(lines)
