"""Reference coverage: a clip outside the checkpoint's statistics is named, with its feature;
the built-in set moves every joint, so its normaliser has no zero-spread joint."""

from __future__ import annotations

import logging

import numpy as np
import torch
from tensordict import TensorDict

from pgmt import robot
from pgmt.eval.coverage import reference_coverage, warn_uncovered
from pgmt.motion.library import MotionLibrary
from pgmt.motion.process import process_clip
from pgmt.motion.testing import synthetic_raw_clip
from pgmt.rl.normalizer import ObservationNormalizer

WRIST = robot.JOINT_NAMES.index("left_wrist_roll_joint")


def _library() -> MotionLibrary:
    calm = synthetic_raw_clip(num_frames=200, name="calm", joint_amp=0.1)
    wild = synthetic_raw_clip(num_frames=200, name="wild", joint_amp=0.1)
    t = np.arange(200) / 50.0
    wild.joint_pos[100:, WRIST] += 1.2 * np.sin(2 * np.pi * 0.5 * t[100:])  # half the clip
    return MotionLibrary([process_clip(calm), process_clip(wild)])


def test_a_clip_beyond_the_statistics_is_named_with_its_feature(caplog):
    lib = _library()
    default = torch.tensor(robot.DEFAULT_JOINT_POS, dtype=torch.float32)
    calm = slice(0, int(lib.num_frames[0]))
    ref = torch.cat((lib.joint_pos[calm] - default, lib.joint_vel[calm], torch.zeros(200, 3)), -1)
    norm = ObservationNormalizer({("obs", "reference"): (5, 61)})
    norm.update(TensorDict({"obs": {"reference": ref[:, None].expand(-1, 5, -1)}}, [200]))
    cov = {c.clip: c for c in reference_coverage(lib, norm, default, sigma_warn=6.0)}
    assert cov["calm"].frames_outside == 0.0 and cov["calm"].max_sigma < 3.0
    wild = cov["wild"]
    # calm's wrist spans +-0.1 rad (std 0.07): a swing of 1.2 rad is ~17 sigma
    assert wild.worst_feature.endswith("left_wrist_roll_joint") and wild.max_sigma > 10
    assert 0.2 < wild.frames_outside < 0.5  # only part of the swinging half
    with caplog.at_level(logging.WARNING, logger="pgmt.eval.coverage"):
        warn_uncovered(list(cov.values()), share_warn=0.01)
    assert [r.getMessage().split(":")[0] for r in caplog.records] == ["clip wild"]


def test_the_builtin_set_moves_every_joint():
    """Before the wrist/waist clip, left shoulder yaw and all six wrist joints were exactly 0
    in every built-in frame (a spread of 0 in the normaliser)."""
    from pgmt.motion.builtin import builtin_clips
    from pgmt.motion.config import MotionConfig

    clips = builtin_clips(MotionConfig())
    q = np.concatenate([c.joint_pos for c in clips])
    qd = np.concatenate([c.joint_vel for c in clips])
    still = [n for n, s in zip(robot.JOINT_NAMES, q.std(0), strict=True) if s < 0.02]
    slow = [n for n, s in zip(robot.JOINT_NAMES, qd.std(0), strict=True) if s < 0.05]
    assert not still and not slow, (still, slow)
