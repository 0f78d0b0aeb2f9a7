"""Motion file formats: round trips, joint-name checks, every bad-input case, datasets."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from pgmt.motion.cache import BEYONDMIMIC_KEYS, load_processed, save_processed
from pgmt.motion.config import MotionConfig, ValidationConfig
from pgmt.motion.formats import (
    MotionFormatError,
    MotionWarning,
    read_beyondmimic_npz,
    read_clip,
    read_holosoma_npz,
    read_lafan_csv,
    resolve_dataset,
    write_holosoma_npz,
    write_lafan_csv,
)
from pgmt.motion.process import process_clip
from pgmt.motion.testing import synthetic_raw_clip
from pgmt.robot import BODY_NAMES, JOINT_NAMES


@pytest.fixture
def raw():
    return synthetic_raw_clip(num_frames=40, fps=30.0)


def _write_csv(path, raw):
    write_lafan_csv(path, raw.root_pos_w, raw.root_quat_w, raw.joint_pos)
    return path


def _no_warnings():
    ctx = warnings.catch_warnings()
    ctx.__enter__()
    warnings.simplefilter("error", MotionWarning)
    return ctx


def test_lafan_csv_round_trip(tmp_path, raw):
    path = _write_csv(tmp_path / "a.csv", raw)
    table = np.loadtxt(path, delimiter=",")
    assert table.shape == (40, 36)
    np.testing.assert_allclose(
        table[:, 3:7], raw.root_quat_w[:, [1, 2, 3, 0]], atol=1e-8
    )  # x y z w
    back = read_lafan_csv(path)
    assert back.fps == 30.0 and back.source_format == "lafan_csv" and back.name == "a"
    np.testing.assert_allclose(back.root_pos_w, raw.root_pos_w, atol=1e-8)
    np.testing.assert_allclose(back.root_quat_w, raw.root_quat_w, atol=1e-8)
    np.testing.assert_allclose(back.joint_pos, raw.joint_pos, atol=1e-8)
    assert read_lafan_csv(path, max_frames=7).num_frames == 7


def test_crlf_csv_reads(tmp_path, raw):
    path = _write_csv(tmp_path / "a.csv", raw)
    crlf = tmp_path / "b.csv"
    crlf.write_bytes(path.read_bytes().replace(b"\n", b"\r\n"))
    np.testing.assert_allclose(read_lafan_csv(crlf).joint_pos, raw.joint_pos, atol=1e-8)


def test_processed_npz_is_beyondmimic_and_round_trips(tmp_path, raw):
    clip = process_clip(raw, MotionConfig(fps=50))
    path = save_processed(tmp_path / "clip.npz", clip)
    with np.load(path) as d:  # plain np.load, no pickles: what mjlab/BeyondMimic tooling does
        for key in BEYONDMIMIC_KEYS:
            assert key in d.files
        T, B = clip.num_frames, len(BODY_NAMES)
        assert d["fps"].shape == (1,) and d["fps"][0] == 50
        assert d["joint_pos"].shape == (T, 29) and d["joint_vel"].shape == (T, 29)
        for key, w in (
            ("body_pos_w", 3),
            ("body_quat_w", 4),
            ("body_lin_vel_w", 3),
            ("body_ang_vel_w", 3),
        ):
            assert d[key].shape == (T, B, w)
        assert tuple(d["body_names"]) == BODY_NAMES and tuple(d["joint_names"]) == JOINT_NAMES
        assert d["contacts"].shape == (T, 2)
    loaded = load_processed(path)
    for key in ("joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "contacts"):
        np.testing.assert_array_equal(getattr(loaded, key), getattr(clip, key))
    assert loaded.tags == clip.tags and loaded.source_hash == clip.source_hash
    # read back as a BeyondMimic source and process again: the same motion
    src = read_beyondmimic_npz(path)
    assert src.source_format == "beyondmimic_npz" and src.fps == 50
    again = process_clip(src, MotionConfig(fps=50))
    np.testing.assert_allclose(again.joint_pos, clip.joint_pos, atol=1e-6)
    np.testing.assert_allclose(again.body_pos_w, clip.body_pos_w, atol=1e-5)
    np.testing.assert_allclose(again.body_lin_vel_w, clip.body_lin_vel_w, atol=1e-3)


def test_plain_beyondmimic_npz_without_pgmt_keys(tmp_path, raw):
    clip = process_clip(raw, MotionConfig(fps=50))
    path = tmp_path / "bm.npz"
    np.savez(
        path, **{k: (np.array([50]) if k == "fps" else getattr(clip, k)) for k in BEYONDMIMIC_KEYS}
    )
    assert read_clip(path).source_format == "beyondmimic_npz"
    again = process_clip(read_clip(path), MotionConfig(fps=50))
    np.testing.assert_allclose(again.body_pos_w, clip.body_pos_w, atol=1e-5)


def test_beyondmimic_npz_with_wrong_joint_order_is_rejected(tmp_path, raw):
    clip = process_clip(raw, MotionConfig(fps=50))
    perm = np.arange(29)[::-1]  # a foreign joint ordering, no names in the file
    arrays = {k: getattr(clip, k) for k in BEYONDMIMIC_KEYS if k != "fps"}
    arrays["joint_pos"] = clip.joint_pos[:, perm]
    np.savez(tmp_path / "bad.npz", fps=np.array([50]), **arrays)
    with pytest.raises(MotionFormatError, match="joint order"):
        process_clip(read_clip(tmp_path / "bad.npz"), MotionConfig(fps=50))


def test_holosoma_round_trip_and_name_reordering(tmp_path, raw):
    path = tmp_path / "h.npz"
    write_holosoma_npz(
        path, 30.0, raw.root_pos_w, raw.root_quat_w, raw.joint_pos, body_names=BODY_NAMES
    )
    back = read_clip(path)
    assert back.source_format == "holosoma_npz" and back.fps == 30.0
    np.testing.assert_allclose(back.joint_pos, raw.joint_pos)
    np.testing.assert_allclose(back.root_quat_w, raw.root_quat_w)
    # a file whose joints are stored in another order, with names, reads into pgmt order
    perm = np.random.default_rng(0).permutation(29)
    qpos = np.concatenate([raw.root_pos_w, raw.root_quat_w, raw.joint_pos[:, perm]], 1)
    np.savez(tmp_path / "p.npz", fps=30, joint_pos=qpos, joint_vel=np.zeros((40, 35)),
             joint_names=np.array(JOINT_NAMES)[perm])  # fmt: skip
    np.testing.assert_allclose(read_holosoma_npz(tmp_path / "p.npz").joint_pos, raw.joint_pos)


def test_csv_to_processed_to_csv_round_trip(tmp_path, raw):
    clip = process_clip(_read(tmp_path, raw), MotionConfig(fps=50))
    out = tmp_path / "out.csv"
    write_lafan_csv(out, clip.body_pos_w[:, 0], clip.body_quat_w[:, 0], clip.joint_pos)
    again = process_clip(read_lafan_csv(out, fps=50), MotionConfig(fps=50))
    np.testing.assert_allclose(again.body_pos_w, clip.body_pos_w, atol=1e-5)
    np.testing.assert_allclose(again.joint_pos, clip.joint_pos, atol=1e-6)


def _read(tmp_path, raw):
    return read_lafan_csv(_write_csv(tmp_path / "src.csv", raw))


# --- bad input ---------------------------------------------------------------------------------


def test_wrong_column_count(tmp_path):
    p = tmp_path / "w.csv"
    np.savetxt(p, np.zeros((5, 35)), delimiter=",")
    with pytest.raises(MotionFormatError, match=r"w\.csv.*35 columns.*36"):
        read_lafan_csv(p)


def test_empty_files(tmp_path):
    (tmp_path / "e.csv").write_text("")
    with pytest.raises(MotionFormatError, match="empty"):
        read_clip(tmp_path / "e.csv")
    (tmp_path / "e.npz").write_bytes(b"")
    with pytest.raises(MotionFormatError, match="empty"):
        read_clip(tmp_path / "e.npz")
    np.savez(tmp_path / "z.npz", fps=30, joint_pos=np.zeros((0, 36)))
    with pytest.raises(MotionFormatError, match="no frames"):
        read_clip(tmp_path / "z.npz")


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nan_inf_named_with_file_and_frame(tmp_path, raw, bad):
    raw.joint_pos[17, 3] = bad
    with pytest.raises(MotionFormatError, match=r"frame 17: joint angle left_knee_joint"):
        process_clip(raw)


def test_nan_in_csv_names_the_file(tmp_path, raw):
    raw.root_pos_w[5, 2] = np.nan
    src = _read(tmp_path, raw)
    with pytest.raises(MotionFormatError, match=r"src\.csv: frame 5: root position z"):
        process_clip(src)


def test_zero_and_far_from_unit_quaternions_are_errors(raw):
    raw.root_quat_w[9] = 0.0
    with pytest.raises(MotionFormatError, match="frame 9: root quaternion norm 0"):
        process_clip(raw)
    raw2 = synthetic_raw_clip(num_frames=40, fps=30.0)
    raw2.root_quat_w[4] *= 1.5
    with pytest.raises(MotionFormatError, match="frame 4.*norm 1.5"):
        process_clip(raw2)


def test_near_unit_quaternions_renormalised_with_warning(raw):
    ref = process_clip(synthetic_raw_clip(num_frames=40, fps=30.0))
    raw.root_quat_w[10:13] *= 1.02
    with pytest.warns(MotionWarning, match="renormalised .* 3 frames .*frame 10"):
        clip = process_clip(raw)
    assert any("renormalised" in w for w in clip.warnings)
    np.testing.assert_allclose(clip.body_quat_w, ref.body_quat_w, atol=1e-6)


def test_sign_flips_made_continuous_with_warning(raw):
    ref = process_clip(synthetic_raw_clip(num_frames=40, fps=30.0))
    raw.root_quat_w[20:25] *= -1.0  # the same rotations, flipped sign: two flips
    with pytest.warns(MotionWarning, match="sign flips between 2 frame pairs .*frames 19-20"):
        clip = process_clip(raw)
    q = clip.body_quat_w[:, 0]
    assert ((q[1:] * q[:-1]).sum(-1) > 0).all()
    np.testing.assert_allclose(clip.body_pos_w, ref.body_pos_w, atol=1e-6)
    np.testing.assert_allclose(clip.body_ang_vel_w, ref.body_ang_vel_w, atol=1e-4)


def test_joints_beyond_limits_clipped_and_counted(raw):
    from pgmt.motion.process import g1_info

    hi = g1_info().joint_range[3, 1]  # left knee upper limit
    raw.joint_pos[5:9, 3] = hi + 0.3
    with pytest.warns(MotionWarning, match=r"limits in 4 of 40 frames .*frame 5.*left_knee_joint"):
        clip = process_clip(raw, MotionConfig(fps=30))
    assert clip.joint_pos[:, 3].max() <= hi + 1e-6
    np.testing.assert_allclose(clip.joint_pos[5:9, 3], hi, atol=1e-6)


def test_missing_or_bad_fps(tmp_path, raw):
    qpos = np.concatenate([raw.root_pos_w, raw.root_quat_w, raw.joint_pos], 1)
    np.savez(tmp_path / "nofps.npz", joint_pos=qpos)
    with pytest.raises(MotionFormatError, match="no frame rate.*fps="):
        read_clip(tmp_path / "nofps.npz")
    assert read_clip(tmp_path / "nofps.npz", fps=25).fps == 25
    np.savez(tmp_path / "zero.npz", joint_pos=qpos, fps=0)
    with pytest.raises(MotionFormatError, match="not a positive number"):
        read_clip(tmp_path / "zero.npz")


def test_duplicated_and_missing_joint_names(tmp_path, raw):
    qpos = np.concatenate([raw.root_pos_w, raw.root_quat_w, raw.joint_pos], 1)
    names = list(JOINT_NAMES)
    names[5] = names[4]
    np.savez(tmp_path / "dup.npz", fps=30, joint_pos=qpos, joint_names=np.array(names))
    with pytest.raises(MotionFormatError, match="duplicated joint names.*left_ankle_pitch_joint"):
        read_clip(tmp_path / "dup.npz")
    names = list(JOINT_NAMES)
    names[5] = "left_foot_joint"
    np.savez(tmp_path / "miss.npz", fps=30, joint_pos=qpos, joint_names=np.array(names))
    with pytest.raises(
        MotionFormatError,
        match="unknown: \\['left_foot_joint'\\].*missing: \\['left_ankle_roll_joint'\\]",
    ):
        read_clip(tmp_path / "miss.npz")


def test_pickled_joint_names_are_refused_clearly(tmp_path, raw):
    qpos = np.concatenate([raw.root_pos_w, raw.root_quat_w, raw.joint_pos], 1)
    np.savez(
        tmp_path / "o.npz", fps=30, joint_pos=qpos, joint_names=np.array(JOINT_NAMES, dtype=object)
    )
    with pytest.raises(MotionFormatError, match="pickled object array"):
        read_clip(tmp_path / "o.npz")


def test_too_short_and_wrong_shapes(tmp_path, raw):
    with pytest.raises(MotionFormatError, match="1 frame"):
        process_clip(synthetic_raw_clip(num_frames=1))
    np.savez(tmp_path / "s.npz", fps=30, joint_pos=np.zeros((4, 30)))
    with pytest.raises(MotionFormatError, match=r"\(4, 30\)"):
        read_clip(tmp_path / "s.npz")
    with pytest.raises(MotionFormatError, match="unknown motion file type"):
        read_clip(tmp_path / "x.bvh")


# --- datasets ----------------------------------------------------------------------------------


def test_dataset_specs(tmp_path, raw):
    (tmp_path / "d" / "sub").mkdir(parents=True)
    a = _write_csv(tmp_path / "d" / "a.csv", raw)
    b = _write_csv(tmp_path / "d" / "sub" / "b.csv", raw)
    assert resolve_dataset(tmp_path / "d") == sorted([str(a), str(b)])
    assert resolve_dataset(str(tmp_path / "d" / "*.csv")) == [str(a)]
    lst = tmp_path / "list.txt"
    lst.write_text("# clips\nd/sub/b.csv\nbuiltin\n")
    assert resolve_dataset(lst) == [str(b), "builtin"]
    assert resolve_dataset([str(a), "builtin"]) == [str(a), "builtin"]
    with pytest.raises(MotionFormatError, match="not a file, folder"):
        resolve_dataset(tmp_path / "nope")
    with pytest.raises(MotionFormatError, match="glob matches no files"):
        resolve_dataset(str(tmp_path / "*.npz"))


# --- what no motion can be ---------------------------------------------------------------------


def test_root_speed_limit_between_frames(raw):
    raw.root_pos_w[20:, 1] += 0.4  # 0.4 m in one frame at 30 fps = 12 m/s: a fast, real step
    process_clip(raw)
    fast = synthetic_raw_clip(num_frames=40, fps=30.0)
    fast.root_pos_w[20:, 1] += 0.6  # 18 m/s
    with pytest.raises(MotionFormatError, match=r"frames 19-20: the root jumps 0\.6 m \(18\.\d+"):
        process_clip(fast)


def test_upside_down_clip_is_refused_unless_the_checks_are_turned_off(raw):
    yaw = raw.root_quat_w  # (cos, 0, 0, sin) of the heading; times a half turn about y:
    raw.root_quat_w = np.stack([0 * yaw[:, 0], -yaw[:, 3], yaw[:, 0], 0 * yaw[:, 0]], 1)
    raw.root_pos_w[:, 2] += 0.5  # feet up in the air, head at the standing pelvis height
    checks = [  # (turned off so far, what refuses the clip next)
        ({}, "frame 0: the pelvis is tilted 180 deg.*other order"),  # reordered, it is upright
        ({"quat_order_margin": 2.0}, "frame 0: the pelvis is upside down in 40 of 40"),
        ({"max_upside_down_fraction": 1.0}, "frame 0: both feet are above the pelvis in 40 of 40"),
    ]
    off: dict = {}
    for more, pattern in checks:
        off.update(more)
        with pytest.raises(MotionFormatError, match=pattern):
            process_clip(replace(raw), MotionConfig(validation=ValidationConfig(**off)))
    off["max_feet_above_pelvis_fraction"] = 1.0
    clip = process_clip(raw, MotionConfig(validation=ValidationConfig(**off)))
    assert (clip.body_pos_w[:, 6, 2] > clip.body_pos_w[:, 0, 2]).all()  # a handstand, kept


def test_source_rate_and_duration_are_bounded():
    with pytest.raises(MotionFormatError, match=r"<synthetic>: source frame rate fps=0\.5"):
        process_clip(synthetic_raw_clip(num_frames=40, fps=0.5))
    short = MotionConfig(validation=ValidationConfig(max_duration_s=1.0))
    with pytest.raises(MotionFormatError, match=r"last 2 s, more than max_duration_s=1"):
        process_clip(synthetic_raw_clip(num_frames=61, fps=30.0), short)
