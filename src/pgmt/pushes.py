"""Pushes and kicks: an impulse on one body during an episode, and how long tracking takes to
come back (the spec and the rule; `pgmt.sim2sim.pushes` and `TrackingEnv.set_disturbances` apply
them).

A `Push` of ``impulse_ns`` (N s) on ``body`` starting at ``at_s`` is a constant horizontal
force ``impulse_ns / duration_s`` at the body's centre of mass (MuJoCo's ``xfrc_applied``) for
the control steps that cover ``duration_s``, in the direction ``direction_deg`` from the
robot's heading when the push starts (0: forward, 90: to its left). The G1 weighs ~35 kg, so
35 N s on the pelvis is about 1 m/s of the whole robot's momentum.

Recovery time: from the push's start to the first step after it ends at which the body
position error is back within `RECOVERY_MARGIN_M` of its mean over the second before the push
(None: not back before the episode ended).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from pgmt import robot

RECOVERY_MARGIN_M = 0.02
"""How close (m) to its pre-push level the body position error must come to count as recovered."""


@dataclass(frozen=True)
class Push:
    body: str
    impulse_ns: float
    at_s: float
    direction_deg: float = 0.0
    duration_s: float = 0.1

    def __post_init__(self) -> None:
        if self.body not in robot.BODY_NAMES:
            raise ValueError(f"push body {self.body!r}: use one of pgmt.robot.BODY_NAMES "
                             "(pelvis, torso_link, left_wrist_yaw_link, ...)")  # fmt: skip
        if not (self.impulse_ns >= 0 and self.at_s >= 0 and self.duration_s > 0):
            raise ValueError(f"push {self}: the impulse and start must be >= 0, the duration > 0")

    @classmethod
    def parse(cls, text: str) -> Push:
        """``BODY:IMPULSE@TIME[:DIRECTION]`` (N s, s, deg), e.g. ``pelvis:30@2`` or
        ``torso_link:20@1.5:90``."""
        try:
            body, rest = text.split(":", 1)
            impulse, rest = rest.split("@", 1)
            at, _, direction = rest.partition(":")
            return cls(body, float(impulse), float(at), float(direction or 0.0))
        except ValueError as err:
            raise ValueError(f"{text!r}: use BODY:IMPULSE@TIME[:DIRECTION], e.g. pelvis:30@2:90 "
                             f"({err})") from None  # fmt: skip

    def steps(self, control_dt_s: float) -> range:
        """The control steps (1-based, the step whose physics the force acts in) it covers."""
        first = int(round(self.at_s / control_dt_s)) + 1
        return range(first, first + max(1, int(round(self.duration_s / control_dt_s))))

    def as_dict(self) -> dict:
        return asdict(self)


def recovery_s(push: Push, pos_err_m: list[float], control_dt_s: float) -> float | None:
    """Seconds from ``push``'s start until the per-step body position error (step t at index
    t - 1) is back within `RECOVERY_MARGIN_M` of its mean over the second before the push."""
    steps = push.steps(control_dt_s)
    before = pos_err_m[max(0, steps.start - 1 - round(1.0 / control_dt_s)) : steps.start - 1]
    if not before:
        return None
    level = float(np.mean(before)) + RECOVERY_MARGIN_M
    for t in range(steps.stop, len(pos_err_m) + 1):
        if pos_err_m[t - 1] <= level:
            return (t - steps.start) * control_dt_s
    return None
