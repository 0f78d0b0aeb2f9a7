"""How far each clip's reference lies outside a checkpoint's observation statistics.

A policy sees the reference joint positions and velocities through its normaliser; a clip
whose values lie many sigmas outside what training showed (a wrist the training motions never
turned, a knee bent further than any of them) is a clip the policy has not learned, whatever
the evaluation then says. Evaluation reports, per clip, the share of frames with any reference
joint feature beyond ``sigma_warn`` of the statistics, and warns for each clip where that share
is above ``share_warn``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import torch

from pgmt.rl.normalizer import ObservationNormalizer

log = logging.getLogger(__name__)

REFERENCE_KEY = ("obs", "reference")
SIGMA_WARN = 6.0
"""Reference values beyond this many sigmas of the checkpoint's statistics (before the
normaliser's clip) count as outside them."""
SHARE_WARN = 0.01
"""A clip with more than this share of its frames outside the statistics is warned about
(real joint velocities are heavy-tailed: 0.6% of frames of the LAFAN1 clips a stage-1 policy
trained on lie beyond 6 sigma of its statistics, and up to 24% of the rare dance ones)."""


@dataclass(frozen=True)
class ClipCoverage:
    clip: str
    frames_outside: float  # share of the clip's frames with a joint feature beyond the bound
    max_sigma: float  # the largest distance, in sigmas
    worst_feature: str  # where it is, e.g. "joint_vel.left_wrist_roll_joint"

    def as_dict(self) -> dict:
        return {"clip": self.clip, "frames_outside": round(self.frames_outside, 4),
                "max_sigma": round(self.max_sigma, 2), "worst_feature": self.worst_feature}  # fmt: skip


def reference_coverage(
    motions, normalizer: ObservationNormalizer, default_joint_pos: torch.Tensor,
    sigma_warn: float = SIGMA_WARN,
) -> list[ClipCoverage]:  # fmt: skip
    """Per clip of ``motions`` (a `MotionLibrary`): its reference joint positions (relative to
    ``default_joint_pos [29]``) and velocities against the statistics of the first reference
    slot (the frame at the current step), as the observation builds them."""
    from pgmt.robot import JOINT_NAMES

    if REFERENCE_KEY not in normalizer.keys:
        return []
    j = len(JOINT_NAMES)
    x = torch.cat((motions.joint_pos - default_joint_pos.to(motions.joint_pos), motions.joint_vel),
                  dim=-1).float()  # [F, 58]  # fmt: skip
    shift, scale = normalizer.shift_scale(REFERENCE_KEY, torch.float32)  # [K, 61]
    z = ((x - shift[0, : 2 * j].to(x.device)) / scale[0, : 2 * j].to(x.device)).abs()  # [F, 58]
    names = [f"joint_pos.{n}" for n in JOINT_NAMES] + [f"joint_vel.{n}" for n in JOINT_NAMES]
    out = []
    for c, name in enumerate(motions.clip_names):
        start = int(motions.offsets[c])
        zc = z[start : start + int(motions.num_frames[c])]
        worst = int(zc.max(0).values.argmax())
        out.append(ClipCoverage(
            clip=name, frames_outside=float((zc > sigma_warn).any(-1).float().mean()),
            max_sigma=float(zc.max()), worst_feature=names[worst],
        ))  # fmt: skip
    return out


def warn_uncovered(
    coverage: list[ClipCoverage], sigma_warn: float = SIGMA_WARN, share_warn: float = SHARE_WARN
) -> None:
    """One warning per clip with more than ``share_warn`` of its frames outside the statistics."""
    for c in coverage:
        if c.frames_outside > share_warn:
            log.warning(
                "clip %s: %.1f%% of its frames put a reference joint value beyond %g sigma of "
                "the checkpoint's observation statistics (worst %s at %.1f sigma): motion the "
                "policy rarely or never saw in training", c.clip, 100 * c.frames_outside,
                sigma_warn, c.worst_feature, c.max_sigma,
            )  # fmt: skip
