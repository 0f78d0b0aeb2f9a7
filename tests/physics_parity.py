"""Judging whether a float32 simulator tracks C MuJoCo (float64) from the same start.

Robots under random targets slap their feet on the ground. A contact whose distance is within
float32 rounding of zero exists in one engine and not in the other, and from that substep on
the two worlds follow different, equally valid trajectories (measured with mujoco 4.2 /
mujoco-warp 4.2, seed 0, 16 worlds: world 14 agreed to 2.7e-5 rad after 4 control steps; in
the 5th, C MuJoCo found 6 foot contacts and mujoco-warp 5, one at a distance of -1e-5 m, and
the ankle roll differed by 0.085 rad). So a single world's worst error measures luck, not
parity. What a bug cannot imitate:

- **agreement before any departure**: a world leaves the tolerance only by a jump, from within
  ``calm`` at most `FLIP_STEPS` control steps earlier (a flip: the contact decided otherwise in
  a late substep shows in full one step later; seen on an H200, world 4: calm, then between
  calm and tol, then 2.9e-2), never by drifting there, and never from step 0;
- **rarity**: at most ``max_flips`` worlds flip within the horizon;
- the other worlds agree within ``tol`` for the whole horizon.

A wrong gain, a missed reset or a stale model field moves every world from its first steps.
"""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor

FLIP_STEPS = 2


@dataclass(frozen=True)
class ParityVerdict:
    err: Tensor  # [T, N] max |qpos difference| per control step and world
    flips: list[int]  # worlds that left the tolerance by a jump after agreeing within calm
    drifts: list[int]  # worlds that left it any other way
    worst_kept: float  # worst error over the worlds that never left the tolerance

    def describe(self) -> str:
        worst = self.err.amax(0)
        return (
            f"flips {self.flips}, drifts {self.drifts}, worst of the kept worlds "
            f"{self.worst_kept:.2e}; per-world worst {[f'{x:.1e}' for x in worst.tolist()]}"
        )


def judge(traj: Tensor, ref: Tensor, tol: float, calm: float) -> ParityVerdict:
    """Classify every world of ``traj [T, N, nq]`` against ``ref [T, N, nq]`` (same targets)."""
    err = (traj.double() - ref.double()).abs().amax(-1)  # [T, N]
    flips, drifts = [], []
    for w in range(err.shape[1]):
        out = (err[:, w] > tol).nonzero()
        if out.numel() == 0:
            continue
        t = int(out[0])  # first step beyond tol
        s = int((err[:, w] > calm).nonzero()[0])  # first step beyond calm (s <= t)
        (flips if s >= 1 and t - s < FLIP_STEPS else drifts).append(w)
    kept = [w for w in range(err.shape[1]) if w not in flips + drifts]
    worst = float(err[:, kept].max()) if kept else float("inf")
    return ParityVerdict(err=err, flips=flips, drifts=drifts, worst_kept=worst)


def assert_parity(traj: Tensor, ref: Tensor, tol: float, calm: float, max_flips: int) -> None:
    """The rules of the module docstring; the message lists every world's error profile."""
    v = judge(traj, ref, tol, calm)
    assert not v.drifts and len(v.flips) <= max_flips, v.describe()
