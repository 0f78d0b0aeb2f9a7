"""The two real LAFAN1-G1 clips (when ../shared/motions exists): import and sanity."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pgmt.motion.cache import load_clip
from pgmt.motion.config import MotionConfig
from pgmt.robot import DEFAULT_ROOT_HEIGHT

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "motions"
pytestmark = pytest.mark.skipif(not SHARED.is_dir(), reason=f"{SHARED} not present")


@pytest.fixture(scope="module")
def cfg(tmp_path_factory):
    return MotionConfig(max_frames=1000, cache_dir=str(tmp_path_factory.mktemp("cache")))


def _runs(mask: np.ndarray) -> int:
    return int((np.diff(mask.astype(int)) != 0).sum())


def test_walk_clip_imports_and_looks_sane(cfg):
    clip = load_clip(SHARED / "walk1_subject1.csv", cfg)
    assert clip.fps == 50 and clip.fps_in == 30 and clip.source_format == "lafan_csv"
    assert clip.duration_s == pytest.approx(999 / 30, abs=1 / 50)
    pelvis_z = clip.body_pos_w[:, 0, 2]
    assert abs(pelvis_z[:25].mean() - DEFAULT_ROOT_HEIGHT) < 0.1  # standing at the start
    assert np.isfinite(clip.body_lin_vel_w).all()
    assert clip.tag == "locomotion"
    # while walking, the feet alternate: many touch-downs per foot, at least one foot on the
    # ground nearly always, and the swing phases of the two feet hardly overlap
    c = clip.contacts
    speed = np.linalg.norm(clip.body_lin_vel_w[:, 0, :2], axis=1)
    walking = speed > 0.5
    assert walking.mean() > 0.3
    cw = c[walking]
    assert _runs(cw[:, 0]) >= 10 and _runs(cw[:, 1]) >= 10
    assert cw.any(axis=1).mean() > 0.95
    assert (~cw[:, 0] & ~cw[:, 1]).mean() < 0.05
    assert 0.2 < cw[:, 0].mean() < 0.9 and 0.2 < cw[:, 1].mean() < 0.9
    # stance feet barely move: horizontal speed of a foot labelled in contact
    foot_v = np.linalg.norm(clip.body_lin_vel_w[:, [6, 12], :2], axis=-1)
    assert np.median(foot_v[c]) < 0.1


def test_dance_clip_imports(cfg):
    clip = load_clip(SHARED / "dance1_subject2.csv", cfg)
    assert clip.num_frames == len(np.arange(0, 999 / 30 + 1e-9, 1 / 50))
    assert abs(clip.body_pos_w[:10, 0, 2].mean() - DEFAULT_ROOT_HEIGHT) < 0.1
    assert np.isfinite(clip.joint_vel).all() and np.isfinite(clip.body_ang_vel_w).all()
    q = clip.body_quat_w
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-5)
