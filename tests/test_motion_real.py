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


LAFAN1 = SHARED / "lafan1_g1"


def _lafan1_cfg(*overrides: str):
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from pgmt.runconfig import conf_dir, parse

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["motion=lafan1", *overrides])
    return parse(OmegaConf.to_container(cfg, resolve=True))


@pytest.mark.skipif(not LAFAN1.is_dir(), reason=f"{LAFAN1} not present")
def test_motion_lafan1_groups_every_clip_by_its_action_name(monkeypatch):
    """The 36 clips of the training set fall into the four motion groups by their action names
    (walk/run/sprint, jumps/fight, dance, fallAndGetUp), each clip matched by exactly one rule."""
    from fnmatch import fnmatchcase

    monkeypatch.setenv("PGMT_LAFAN1_DIR", str(LAFAN1))
    cfg = _lafan1_cfg()
    assert cfg.motion.dataset == str(LAFAN1)
    names = sorted(p.stem for p in LAFAN1.glob("*.csv"))
    groups = {}
    for name in names:
        hits = [tag for pattern, tag in cfg.motion.tag_rules.items() if fnmatchcase(name, pattern)]
        assert len(hits) == 1, (name, hits)
        groups[hits[0]] = groups.get(hits[0], 0) + 1
    assert groups == {"locomotion": 17, "dynamic": 6, "expressive": 8, "ground": 5}


@pytest.mark.skipif(not LAFAN1.is_dir(), reason=f"{LAFAN1} not present")
def test_motion_lafan1_loads_with_its_groups(monkeypatch, tmp_path):
    from pgmt.motion.library import MotionLibrary, load_dataset

    monkeypatch.setenv("PGMT_LAFAN1_DIR", str(LAFAN1))
    picked = [str(LAFAN1 / f"{n}.csv") for n in ("dance1_subject1", "walk3_subject1",
                                                 "fallAndGetUp1_subject4", "jumps1_subject2")]  # fmt: skip
    cfg = _lafan1_cfg(f"motion.dataset=[{','.join(picked)}]", "motion.max_frames=300",
                      f"motion.cache_dir={tmp_path}")  # fmt: skip
    lib = MotionLibrary(load_dataset(cfg.motion))
    # the heuristic called dance1_subject1 and walk3_subject1 'ground' (long real clips)
    assert dict(zip(lib.clip_names, lib.tags, strict=True)) == {
        "dance1_subject1": "expressive", "walk3_subject1": "locomotion",
        "fallAndGetUp1_subject4": "ground", "jumps1_subject2": "dynamic",
    }  # fmt: skip


def test_motion_lafan1_without_a_folder_says_how_to_give_one(monkeypatch):
    from pgmt.motion.formats import MotionFormatError
    from pgmt.motion.library import load_dataset

    monkeypatch.delenv("PGMT_LAFAN1_DIR", raising=False)
    cfg = _lafan1_cfg()
    with pytest.raises(MotionFormatError, match="PGMT_LAFAN1_DIR.*motion.dataset=PATH"):
        load_dataset(cfg.motion)


@pytest.mark.skipif(not LAFAN1.is_dir(), reason=f"{LAFAN1} not present")
def test_every_lafan1_clip_passes_validation_and_its_mix_ups_do_not():
    """The physical checks refuse none of the 36 real clips (the dance clip's wrist-roll speed
    spikes included) and every clip's quaternion-order and degrees mix-ups."""
    from dataclasses import replace

    from pgmt.motion.config import ValidationConfig
    from pgmt.motion.formats import MotionFormatError, read_lafan_csv
    from pgmt.motion.process import g1_info, validate_and_repair

    info, cfg = g1_info(), ValidationConfig()
    paths = sorted(LAFAN1.glob("*.csv"))
    assert len(paths) == 36
    for path in paths:
        raw = read_lafan_csv(path)
        q = raw.root_quat_w.copy()
        validate_and_repair(replace(raw, warnings=[]), info, cfg)  # no error
        # the file written w x y z: read as x y z w, the reader's w x y z is (z, w, x, y)
        w_first = replace(raw, root_quat_w=q[:, [3, 0, 1, 2]], warnings=[])
        with pytest.raises(MotionFormatError, match="looks w-first"):
            validate_and_repair(w_first, info, cfg)
        # an npz storing x y z w where w x y z belongs
        w_last = replace(raw, source_format="holosoma_npz", root_quat_w=q[:, [1, 2, 3, 0]])
        with pytest.raises(MotionFormatError, match="looks x y z w"):
            validate_and_repair(w_last, info, cfg)
        degrees = replace(raw, joint_pos=np.rad2deg(raw.joint_pos), warnings=[])
        with pytest.raises(MotionFormatError, match="np.deg2rad"):
            validate_and_repair(degrees, info, cfg)
