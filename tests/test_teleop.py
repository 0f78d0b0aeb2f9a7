"""Teleoperation: the wire format, the jitter buffer and frame processing against the clip-file
path, the socket receiver's handling of bad input, and a policy driven over a real socket
against the same clip driven from its file."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from pgmt.motion.builtin import generate_clip
from pgmt.motion.config import MotionConfig
from pgmt.motion.formats import read_clip, write_lafan_csv
from pgmt.motion.library import MotionLibrary
from pgmt.motion.process import g1_info, process_clip, resample
from pgmt.motion.testing import synthetic_raw_clip
from pgmt.stream.frames import FrameProcessor
from pgmt.teleop.buffer import JitterBuffer
from pgmt.teleop.receiver import FrameReceiver
from pgmt.teleop.send import clip_rows, replay
from pgmt.teleop.wire import MAX_LINE_BYTES, FrameError, decode_frame, encode_frame

REPO = Path(__file__).resolve().parents[1]
STAGE1 = REPO / "benchmarks/runs/stage1/checkpoints/iter_0003077.pt"


def _rows(raw) -> np.ndarray:
    """A raw clip's LAFAN1-G1 rows ``[T, 36]`` (quaternion x y z w)."""
    return np.concatenate([raw.root_pos_w, raw.root_quat_w[:, [1, 2, 3, 0]], raw.joint_pos], 1)


@pytest.fixture(scope="module")
def raw30():
    return synthetic_raw_clip(num_frames=120, fps=30.0, speed=0.4, yaw_rate=0.5, joint_amp=0.15)


# ---- wire ---------------------------------------------------------------------------------
def test_wire_round_trip(raw30):
    row = _rows(raw30)[17]
    t, back = decode_frame(encode_frame(0.5666666666, row))
    assert t == pytest.approx(0.5666666666, abs=1e-9)
    np.testing.assert_allclose(back, row, rtol=1e-8, atol=1e-9)
    scaled = row.copy()
    scaled[3:7] *= 1.02  # a slightly off quaternion is renormalised
    np.testing.assert_allclose(decode_frame(encode_frame(0.0, scaled))[1][3:7], row[3:7],
                               atol=1e-8)  # fmt: skip


@pytest.mark.parametrize(
    "line, message",
    [
        (b"1,2,3\n", "3 values; a frame has 37"),
        (b"0," + b",".join([b"0"] * 3 + [b"abc"] + [b"0"] * 32), "value 4 is 'abc', not a number"),
        (b"0," + b",".join([b"0"] * 6 + [b"nan"] + [b"0"] * 29), "value 7 is nan"),
        (b"0," + b",".join([b"0"] * 36), "norm 0; send a unit quaternion"),
        ("0,é".encode(), "not ASCII"),
        (b"0" * (MAX_LINE_BYTES + 1), "a line of 4097 bytes"),
    ],
)
def test_wire_names_what_is_wrong(line, message):
    with pytest.raises(FrameError, match=message):
        decode_frame(line)


# ---- jitter buffer and frame processing ---------------------------------------------------
def test_buffer_resamples_as_the_file_does_and_drops_repeats_and_late_rows(raw30):
    rows = _rows(raw30)
    buf = JitterBuffer(0.02)
    assert buf.take() is None  # nothing yet
    parts = []
    for k in range(len(rows)):
        assert buf.add(k / 30.0, rows[k])
        if k == 5:
            assert not buf.add(k / 30.0, rows[k] + 1.0)  # the same time again
        if k == 9:
            assert not buf.add(2 / 30.0, rows[2] + 1.0)  # its frames are made: too late
        got = buf.take()
        if got is not None:
            parts.append(got)
    assert (buf.repeated, buf.late) == (1, 1)
    pos, quat, joints = (np.concatenate(p) for p in zip(*parts, strict=True))
    ref = resample(raw30.root_pos_w, raw30.root_quat_w, raw30.joint_pos, 30.0, 50.0)
    assert len(pos) == len(ref[0])
    for got, want in zip((pos, quat, joints), ref, strict=True):
        np.testing.assert_allclose(got, want, atol=1e-9)


def test_frames_match_the_processed_clip(raw30):
    """Rows through the wire, the buffer and the processor give the frames the file's
    processing gives (float32); contacts by the windowed rule mostly agree."""
    clip = process_clip(raw30)
    buf, proc = JitterBuffer(0.02), FrameProcessor(50.0)
    out = []
    rows = _rows(raw30)
    for i, r in enumerate(rows):
        buf.add(*decode_frame(encode_frame(i / 30.0, r)))
        got = buf.take()
        if got is not None:
            proc.add(*got)
        f = proc.take(final=i == len(rows) - 1)
        if f is not None:
            out.append(f)
    for name in ("body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w", "joint_pos",
                 "joint_vel"):  # fmt: skip
        got = torch.cat([getattr(f, name) for f in out]).numpy()
        np.testing.assert_allclose(got, getattr(clip, name), atol=2e-6, err_msg=name)
    contacts = torch.cat([f.contacts for f in out]).numpy()
    assert (contacts == clip.contacts).mean() > 0.8


def test_a_one_frame_stream_is_at_rest(raw30):
    proc = FrameProcessor(50.0)
    r = _rows(raw30)[0]
    proc.add(r[None, :3], r[None, [6, 3, 4, 5]], r[None, 7:])
    assert proc.take() is None  # its velocity waits for the next frame
    f = proc.take(final=True)
    assert f.joint_pos.shape == (1, 29) and not f.body_lin_vel_w.any()


# ---- receiver -----------------------------------------------------------------------------
def _send(rx: FrameReceiver, payload: bytes) -> None:
    with socket.create_connection(rx.address) as s:
        s.sendall(payload)


def test_receiver_skips_and_counts_bad_lines_and_ends_with_the_sender(raw30):
    rows = _rows(raw30)
    good = [encode_frame(i / 30.0, rows[i]) for i in range(3)]
    payload = (good[0] + b"\n" + b"1,2,3\n" + good[1] + b"x" * (MAX_LINE_BYTES + 10) + b"\n"
               + good[2])  # fmt: skip
    with FrameReceiver() as rx:
        _send(rx, payload)
        assert rx.closed.wait(5)
        got = rx.poll()
        assert [t for t, _ in got] == pytest.approx([0.0, 1 / 30, 2 / 30])
        assert rx.received == 3 and rx.malformed == 2
        # (the over-long line is caught whole or, split across reads, before its end)
        assert rx.last_error.startswith("line 4: a line ") and "4096" in rx.last_error
        assert rx.end_reason == "the sender closed the connection"


# ---- a policy driven over the socket ------------------------------------------------------
@pytest.fixture(scope="module")
def walk_csv(tmp_path_factory) -> Path:
    """3.3 s of the built-in walk as a 30 Hz LAFAN1-G1 CSV."""
    c = generate_clip("walk", MotionConfig(), g1_info())
    pos, quat, joints = resample(c.body_pos_w[:, 0].astype(float),
                                 c.body_quat_w[:, 0].astype(float),
                                 c.joint_pos.astype(float), 50.0, 30.0)  # fmt: skip
    path = tmp_path_factory.mktemp("teleop") / "walk.csv"
    write_lafan_csv(path, pos[:100], quat[:100], joints[:100])
    return path


@pytest.fixture(scope="module")
def state():
    from pgmt.play import load_training_state

    return load_training_state(STAGE1)


def _from_file(state, path: Path, steps: int):
    from pgmt.build import build_env, load_eval_policy
    from pgmt.play import play_config
    from pgmt.stream.run import track

    lib = MotionLibrary([process_clip(read_clip(path))])
    env = build_env(play_config(state, 1, 24 * 3600.0), "pretrain", lib, 0)
    one = torch.zeros(1, dtype=torch.long)
    env.set_episode_specs(one, one * 0, one * 0, one * 0)
    return track(env, load_eval_policy(state, env), steps)


def _over_socket(state, path: Path, pace: bool, latency_s: float, session=None, run=None,
                 **send):
    from pgmt.teleop.session import TeleopSession

    rows, rate = clip_rows(str(path))
    session = session or TeleopSession(state)
    with FrameReceiver() as rx:
        s = socket.create_connection(rx.address)

        def sender():
            with s:
                replay(s, rows, rate, speed=1.0 if pace else 0.0, **send)

        th = threading.Thread(target=sender)
        th.start()
        if not pace:  # the whole clip is in before the first step
            th.join()
            assert rx.closed.wait(5)
        report = session.run(rx, latency_s=latency_s, pace=pace, **(run or {}))
        th.join()
    return report


def test_a_replayed_stream_tracks_as_the_file(state, walk_csv):
    """The clip over the socket with 0.3 s of look-ahead (all five future frames): the same
    tracking errors as the clip from its file, to 1e-4."""
    from pgmt.teleop.session import TeleopSession

    session = TeleopSession(state)
    report = _over_socket(state, walk_csv, pace=False, latency_s=0.3, session=session)
    # the session's next stream starts afresh; frames in hand are no wait, however long the
    # steps take (the idle time-out counts only while a step waits on its frame)
    again = _over_socket(state, walk_csv, pace=False, latency_s=0.3, session=session,
                         run={"idle_timeout_s": 0.01})  # fmt: skip
    assert again.tracking == report.tracking
    assert report.ended.startswith("the stream ended") and not report.tracking.fell
    assert report.held_steps == 0 and report.malformed_lines == 0
    assert report.frames == 166 and report.tracking.steps == 165
    file = _from_file(state, walk_csv, report.tracking.steps)
    assert report.tracking.body_pos_error_m == pytest.approx(file.body_pos_error_m, abs=1e-4)
    assert report.tracking.joint_error_rad == pytest.approx(file.joint_error_rad, abs=1e-4)
    assert "165 steps" in report.summary()


def test_a_lossy_live_stream_holds_and_recovers(state, walk_csv):
    """Real time at 30 Hz with 10 % of the rows lost, up to 50 ms of send jitter and a garbled
    line, 0.1 s of latency: the run tracks the whole clip within 0.02 m of the file run's
    mean body position error, and reports the bad line."""
    report = _over_socket(state, walk_csv, pace=True, latency_s=0.1, drop=0.1, jitter_s=0.05,
                          seed=3, garbled=[40])  # fmt: skip
    assert report.ended.startswith("the stream ended") and not report.tracking.fell
    assert report.malformed_lines == 1 and "37" in report.last_error
    file = _from_file(state, walk_csv, report.tracking.steps)
    assert abs(report.tracking.body_pos_error_m - file.body_pos_error_m) < 0.02


def test_a_silent_sender_ends_the_run(state, walk_csv):
    from pgmt.teleop.session import run_teleop

    rows, rate = clip_rows(str(walk_csv))
    with FrameReceiver() as rx, socket.create_connection(rx.address) as s:
        s.sendall(b"".join(encode_frame(i / rate, rows[i]) for i in range(20)))
        t0 = time.monotonic()
        report = run_teleop(state, rx, latency_s=0.1, idle_timeout_s=1.0)
    assert report.ended == "no frame for 1 s" and time.monotonic() - t0 < 10
    assert report.held_steps > 5  # the steps past the last frame (0.62 s) held it


def test_the_commands_say_what_to_do(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "pgmt.teleop", str(STAGE1), "--listen", "127.0.0.1:0",
         "--connect-timeout", "0.5"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 2
    assert "no sender connected within 0.5 s; start one with 'python -m pgmt.teleop.send" in (
        out.stderr
    )
    with socket.create_server(("127.0.0.1", 0)) as srv:  # a port nobody listens on afterwards
        port = srv.getsockname()[1]
    clip = tmp_path / "c.csv"
    raw = synthetic_raw_clip(num_frames=10, fps=30.0)
    write_lafan_csv(clip, raw.root_pos_w, raw.root_quat_w, raw.joint_pos)
    out = subprocess.run([sys.executable, "-m", "pgmt.teleop.send", str(clip), "--to",
                          f"127.0.0.1:{port}"], capture_output=True, text=True, timeout=60)  # fmt: skip
    assert out.returncode == 2 and "is the receiver listening?" in out.stderr
