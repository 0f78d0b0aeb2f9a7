"""A corpus of malformed motion files, made here in ``tmp_path`` (no data committed): every file
ends in a `MotionFormatError` that names it, or in a repair recorded in the clip; never in a
traceback or a hang. The CLI imports the whole corpus, goes past every bad file and lists it."""

from __future__ import annotations

import pickle
import re
import signal
import warnings
import zipfile
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from pgmt.config import ConfigError, from_mapping
from pgmt.motion.__main__ import main
from pgmt.motion.config import MotionConfig
from pgmt.motion.formats import (
    MotionFormatError,
    MotionWarning,
    read_clip,
    write_holosoma_npz,
    write_lafan_csv,
)
from pgmt.motion.process import g1_info, process_clip
from pgmt.motion.testing import synthetic_raw_clip
from pgmt.robot import JOINT_NAMES

T = 40  # frames of every corpus clip (30 fps: 1.3 s, a walk with a little turn)


def _raw():
    return synthetic_raw_clip(num_frames=T, fps=30.0)


def _table() -> np.ndarray:
    """A good LAFAN1-G1 table ``[T, 36]``: root xyz, quaternion x y z w, 29 joints."""
    r = _raw()
    return np.concatenate([r.root_pos_w, r.root_quat_w[:, [1, 2, 3, 0]], r.joint_pos], axis=1)


def _qpos() -> np.ndarray:
    """A good holosoma qpos ``[T, 36]`` (quaternion w x y z)."""
    r = _raw()
    return np.concatenate([r.root_pos_w, r.root_quat_w, r.joint_pos], axis=1)


def _csv(edit: Callable[[np.ndarray], None] | None = None):
    """A writer of the synthetic clip as a LAFAN1-G1 CSV, then ``edit``-ed as a table."""

    def write(path: Path) -> None:
        r = _raw()
        write_lafan_csv(path, r.root_pos_w, r.root_quat_w, r.joint_pos)
        if edit:
            table = np.loadtxt(path, delimiter=",")
            edit(table)
            np.savetxt(path, table, delimiter=",", fmt="%.9g")

    return write


def _text(text: str | bytes):
    def write(path: Path) -> None:
        path.write_bytes(text if isinstance(text, bytes) else text.encode())

    return write


def _holosoma(edit: Callable[[dict], None] | None = None):
    def write(path: Path) -> None:
        arrays = dict(fps=np.array(30.0), joint_pos=_qpos(), joint_names=np.array(JOINT_NAMES))
        if edit:
            edit(arrays)
        np.savez(path, **arrays)

    return write


def _beyondmimic(edit: Callable[[dict], None]):
    def write(path: Path) -> None:
        clip = process_clip(_raw(), MotionConfig(fps=30))
        arrays = dict(fps=np.array([30]), joint_pos=clip.joint_pos, body_pos_w=clip.body_pos_w,
                      body_quat_w=clip.body_quat_w)  # fmt: skip
        edit(arrays)
        np.savez(path, **arrays)

    return write


def _w_first(t):
    t[:, 3:7] = t[:, [6, 3, 4, 5]]  # the quaternion written w x y z where x y z w belongs


def _set(rows, cols, value):
    def edit(t):
        t[rows, cols] = value

    return edit


def _jump(t):
    t[20:, 0] += 100.0  # the root 100 m further from frame 20 on: 3,000 m/s at 30 fps


def _degrees(t):
    t[:, 7:] = np.rad2deg(t[:, 7:])


def _flip(t):
    t[20:, 3:7] *= -1.0  # the same rotations, the other sign: repaired with a warning


def _near_unit(t):
    t[10:13, 3:7] *= 1.02  # norms 1.02: renormalised with a warning


def _beyond_limit(t):
    t[5:9, 7 + 3] = g1_info().joint_range[3, 1] + 0.3  # left knee 0.3 rad past its limit


def _one_row(path: Path) -> None:
    np.savetxt(path, _table()[:1], delimiter=",", fmt="%.9g")


def _too_long(path: Path) -> None:
    """4,000 frames at 1 Hz: over the one-hour bound (a wrong rate would build them all)."""
    qpos = np.repeat(_qpos()[:1], 4000, axis=0)
    np.savez(path, fps=np.array(1.0), joint_pos=qpos, joint_names=np.array(JOINT_NAMES))


def _header(path: Path) -> None:
    _csv()(path)
    names = ["x", "y", "z", "qx", "qy", "qz", "qw", *JOINT_NAMES]
    path.write_text(",".join(names) + "\n" + path.read_text())


def _ragged(path: Path) -> None:
    rows = [",".join(f"{v:.6g}" for v in row) for row in _table()]
    rows[17] = ",".join(rows[17].split(",")[:30])
    path.write_text("\n".join(rows) + "\n")


def _truncated_csv(path: Path) -> None:
    _csv()(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # cut inside a row


def _truncated_npz(path: Path) -> None:
    _holosoma()(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _zip_not_npz(path: Path) -> None:
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("readme.txt", "a zip archive, but no arrays in it")


def _bare_npy(path: Path) -> None:
    with open(path, "wb") as f:
        np.save(f, _qpos())  # a .npy array under an .npz name


def _pickle(path: Path) -> None:
    with open(path, "wb") as f:
        pickle.dump({"fps": 30, "joint_pos": _qpos()}, f)


def _garbled_member(path: Path) -> None:
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("joint_pos.npy", "not an array")
        z.writestr("fps.npy", "30")


def _npz_w_last(a):
    a["joint_pos"][:, 3:7] = a["joint_pos"][:, [4, 5, 6, 3]]  # x y z w where w x y z belongs


def _put(key, value):
    def edit(a):
        a[key] = value(a) if callable(value) else value

    return edit


def _drop(key):
    def edit(a):
        del a[key]

    return edit


def _nan_root_z(a):
    a["joint_pos"][:, 2] = np.nan


def _dup_names(a):
    names = list(JOINT_NAMES)
    names[5] = names[4]
    a["joint_names"] = np.array(names)


ERROR = "error"
REPAIR = "repair"

# name -> (writer, outcome, regex the message must match); the file is <name>.csv or .npz
CORPUS: dict[str, tuple[Callable[[Path], None], str, str]] = {
    # --- LAFAN1-G1 CSV ------------------------------------------------------------------------
    "csv_empty.csv": (_text(""), ERROR, "empty file"),
    "csv_blank_lines.csv": (_text("\n\n\n"), ERROR, "no frames"),
    "csv_truncated.csv": (_truncated_csv, ERROR, "not a numeric|columns"),
    "csv_header.csv": (_header, ERROR, "not a numeric"),
    "csv_35_columns.csv": (_text("0.0," * 34 + "0.0\n"), ERROR, "35 columns.*36"),
    "csv_37_columns.csv": (_text(("0.0," * 36 + "0.0\n") * 3), ERROR, "37 columns.*36"),
    "csv_ragged.csv": (_ragged, ERROR, "not a numeric"),
    "csv_text.csv": (_text("hello,world\nthis,is,not,motion\n"), ERROR, "not a numeric"),
    "csv_binary.csv": (_text(bytes(range(256)) * 4), ERROR, "not a numeric"),
    "csv_one_row.csv": (_one_row, ERROR, "1 frame"),
    "csv_nan.csv": (_csv(_set(5, 7 + 3, np.nan)), ERROR, "frame 5: joint angle left_knee_joint"),
    "csv_inf.csv": (_csv(_set(8, 2, np.inf)), ERROR, "frame 8: root position z"),
    "csv_zero_quat.csv": (_csv(_set(9, slice(3, 7), 0.0)), ERROR, "frame 9: .*quaternion norm 0"),
    "csv_far_quat.csv": (_csv(_set(4, slice(3, 7), 0.9)), ERROR, "frame 4: root quaternion norm"),
    "csv_w_first.csv": (_csv(_w_first), ERROR, "looks w-first; LAFAN1 CSV stores x y z w"),
    "csv_z_minus5.csv": (_csv(_set(slice(None), 2, -5.0)), ERROR, "frame 0: pelvis height .*below"),
    "csv_x_1e12.csv": (_csv(_set(slice(None), 0, 1e12)), ERROR, "frame 0: root x = 1e\\+12 m"),
    "csv_jump_100m.csv": (_csv(_jump), ERROR, "frames 19-20: the root jumps 100 m .*3000 m/s"),
    "csv_degrees.csv": (_csv(_degrees), ERROR, "look like degrees.*np.deg2rad"),
    "csv_joint_far.csv": (_csv(_set(7, 7 + 3, 9.0)), ERROR, "frame 7: left_knee_joint = 9 rad"),
    "csv_sign_flip.csv": (_csv(_flip), REPAIR, "sign flips between 1 frame pairs"),
    "csv_near_unit.csv": (_csv(_near_unit), REPAIR, "renormalised .* 3 frames"),
    "csv_beyond_limit.csv": (_csv(_beyond_limit), REPAIR, "limits in 4 of 40 frames.*clipped"),
    # --- npz ----------------------------------------------------------------------------------
    "npz_empty.npz": (_text(""), ERROR, "empty file"),
    "npz_text.npz": (_text("fps=30\n"), ERROR, r"not an npz \(zip\) archive"),
    "npz_bare_npy.npz": (_bare_npy, ERROR, r"not an npz \(zip\) archive"),
    "npz_pickle.npz": (_pickle, ERROR, r"not an npz \(zip\) archive"),
    "npz_truncated.npz": (_truncated_npz, ERROR, "not a readable npz|cannot be read"),
    "npz_zip_not_npz.npz": (_zip_not_npz, ERROR, "without a 'joint_pos' array"),
    "npz_garbled_member.npz": (_garbled_member, ERROR, "not numbers|cannot be read|has shape"),
    "npz_no_fps.npz": (_holosoma(_drop("fps")), ERROR, "no frame rate"),
    "npz_fps_0.npz": (_holosoma(_put("fps", np.array(0.0))), ERROR, "not a positive number"),
    "npz_fps_nan.npz": (_holosoma(_put("fps", np.array(np.nan))), ERROR, "not a positive number"),
    "npz_fps_tiny.npz": (_holosoma(_put("fps", np.array(1e-4))), ERROR, "outside 1..1000 Hz"),
    "npz_fps_two.npz": (_holosoma(_put("fps", np.array([30.0, 60.0]))), ERROR, "one number"),
    "npz_fps_text.npz": (_holosoma(_put("fps", np.array("thirty"))), ERROR, "not a number"),
    "npz_fps_object.npz": (
        _holosoma(_put("fps", np.array(30, dtype=object))), ERROR, "pickled object array",
    ),
    "npz_too_long.npz": (_too_long, ERROR, "last 3999 s, more than max_duration_s=3600"),
    "npz_object_joints.npz": (
        _holosoma(_put("joint_pos", lambda a: a["joint_pos"].astype(object))), ERROR,
        "pickled object array",
    ),
    "npz_string_joints.npz": (
        _holosoma(_put("joint_pos", lambda a: a["joint_pos"].astype(str))), ERROR, "not numbers",
    ),
    "npz_object_names.npz": (
        _holosoma(_put("joint_names", np.array(JOINT_NAMES, dtype=object))), ERROR,
        "pickled object array",
    ),
    "npz_wrong_width.npz": (
        _holosoma(_put("joint_pos", lambda a: a["joint_pos"][:, :30])), ERROR, r"\(40, 30\)",
    ),
    "npz_3d_joints.npz": (
        _holosoma(_put("joint_pos", lambda a: a["joint_pos"][:, :, None])), ERROR, "shape",
    ),
    "npz_no_frames.npz": (
        _holosoma(_put("joint_pos", lambda a: a["joint_pos"][:0])), ERROR, "no frames",
    ),
    "npz_dup_names.npz": (_holosoma(_dup_names), ERROR, "duplicated joint names"),
    "npz_nan.npz": (_holosoma(_nan_root_z), ERROR, "frame 0: root position z is nan"),
    "npz_w_last.npz": (_holosoma(_npz_w_last), ERROR, "looks x y z w .*npz files store w x y z"),
    "npz_bm_missing_quat.npz": (_beyondmimic(_drop("body_quat_w")), ERROR, "'body_quat_w'"),
    "npz_bm_bad_body_shape.npz": (
        _beyondmimic(_put("body_pos_w", lambda a: a["body_pos_w"][..., :2])), ERROR,
        "body_pos_w has shape",
    ),
    "npz_bm_joint_order.npz": (
        _beyondmimic(_put("joint_pos", lambda a: a["joint_pos"][:, ::-1])), ERROR, "joint order",
    ),
}


@contextmanager
def _time_limit(seconds: int):
    """Fail instead of hanging (SIGALRM: pytest runs tests in the main thread)."""

    def expire(signum, frame):
        raise TimeoutError(f"took more than {seconds} s")

    old = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _write_corpus(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for name, (write, _, _) in CORPUS.items():
        write(folder / name)


def test_corpus_is_large_and_mostly_refused():
    outcomes = [outcome for _, outcome, _ in CORPUS.values()]
    assert len(CORPUS) >= 25
    assert outcomes.count(ERROR) >= 40 and outcomes.count(REPAIR) == 3


@pytest.mark.parametrize("name", sorted(CORPUS))
def test_each_malformed_file_is_refused_clearly_or_repaired_with_a_warning(tmp_path, name):
    write, outcome, pattern = CORPUS[name]
    path = tmp_path / name
    write(path)
    with _time_limit(20), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MotionWarning)
        if outcome == ERROR:
            with pytest.raises(MotionFormatError) as info:
                process_clip(read_clip(path), MotionConfig())
            message = str(info.value)
            assert message.startswith(f"{path}: "), message  # names the file
            assert "\n" not in message
            assert re.search(pattern, message), message
        else:
            clip = process_clip(read_clip(path), MotionConfig())
            assert any(re.search(pattern, w) for w in clip.warnings), clip.warnings
            assert any(str(path) in str(w.message) for w in caught)


def test_the_whole_corpus_through_the_cli(tmp_path, capsys):
    src = tmp_path / "corpus"
    _write_corpus(src)
    good = synthetic_raw_clip(num_frames=T, fps=30.0)
    write_lafan_csv(src / "good_walk.csv", good.root_pos_w, good.root_quat_w, good.joint_pos)
    write_holosoma_npz(src / "good_holosoma.npz", 30.0, good.root_pos_w, good.root_quat_w,
                       good.joint_pos)  # fmt: skip
    out = tmp_path / "out"
    with _time_limit(60):
        rc = main(["import", str(src), "--out", str(out), "--cache-dir", str(tmp_path / "c")])
    text = capsys.readouterr().out
    assert rc == 1
    table, _, rest = text.partition("\n\n")
    rows = {line.split()[0]: line for line in table.splitlines()[1:]}
    stems = {Path(n).stem for n in CORPUS} | {"good_walk", "good_holosoma"}
    assert set(rows) == stems  # a row per file
    errors = sorted(n for n, (_, outcome, _) in CORPUS.items() if outcome == ERROR)
    for name in errors:
        assert "ERROR" in rows[Path(name).stem], rows[Path(name).stem]
    failed = rest[rest.index("failed (") :].split("\n\n")[0].splitlines()
    assert failed[0] == f"failed ({len(errors)}):"
    listed = sorted(Path(line.split(": ")[0].strip()).name for line in failed[1:])
    assert listed == errors  # each failure listed as "<file>: <one-line reason>"
    written = sorted(p.stem for p in out.glob("*.npz"))
    repaired = [Path(n).stem for n, (_, outcome, _) in CORPUS.items() if outcome == REPAIR]
    assert written == sorted(["good_walk", "good_holosoma", *repaired])
    assert f"{len(written)} clip(s) written to {out}, {len(errors)} failed" in text
    assert "Traceback" not in text


# --- bad settings ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "fields, pattern",
    [
        ({"fps": 0}, "fps=0"),
        ({"fps": float("nan")}, "fps=nan"),
        ({"fps": float("inf")}, "fps=inf"),
        ({"fps": -50.0}, "fps=-50"),
        ({"fps": 1e-4}, "fps=0.0001"),
        ({"max_frames": 0}, "max_frames=0"),
        ({"max_frames": -5}, "max_frames=-5"),
    ],
)
def test_motion_config_refuses_bad_rates_and_frame_counts(fields, pattern):
    with pytest.raises(ValueError, match=pattern + ".*use"):
        MotionConfig(**fields)
    with pytest.raises(ConfigError, match="config 'motion': " + pattern):
        from_mapping(MotionConfig, fields, path="motion")
