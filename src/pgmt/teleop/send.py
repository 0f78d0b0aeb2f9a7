"""Replay a clip file over the teleoperation socket: ``python -m pgmt.teleop.send CLIP --to
HOST:PORT [--rate HZ] [--speed X] [--drop P] [--jitter S] [--seed N]``.

Sends the file's rows (resampled to ``--rate``, default the file's own) as `pgmt.teleop.wire`
lines stamped ``i / rate`` seconds, paced in real time (``--speed 0``: as fast as the socket
takes them), then closes the connection. ``--drop`` skips that share of the rows and
``--jitter`` delays each send by up to that many seconds, to try a receiver on a poor link.
"""

from __future__ import annotations

import argparse
import socket
import sys
import time
from collections.abc import Iterable

import numpy as np

from pgmt.teleop.wire import encode_frame


def clip_rows(path: str, rate_hz: float | None = None) -> tuple[np.ndarray, float]:
    """The LAFAN1-G1 rows ``[T, 36]`` of a clip file at ``rate_hz`` (default: its own rate)."""
    from pgmt.motion.formats import read_clip
    from pgmt.motion.process import resample

    raw = read_clip(path)
    rate = float(rate_hz or raw.fps)
    pos, quat, joints = resample(raw.root_pos_w, raw.root_quat_w, raw.joint_pos, raw.fps, rate)
    return np.concatenate([pos, quat[:, [1, 2, 3, 0]], joints], axis=1), rate


def replay(
    sock: socket.socket,
    rows: np.ndarray,
    rate_hz: float,
    speed: float = 1.0,
    drop: float = 0.0,
    jitter_s: float = 0.0,
    seed: int = 0,
    garbled: Iterable[int] = (),
) -> int:
    """Send ``rows [T, 36]`` stamped ``i / rate_hz`` over ``sock``; returns the lines sent.
    ``garbled``: row indices sent as a malformed line instead (for tests)."""
    rng = np.random.default_rng(seed)
    garbled = set(garbled)
    start = time.monotonic()
    sent = 0
    for i, row in enumerate(rows):
        if drop > 0 and rng.uniform() < drop:
            continue
        if speed > 0:
            due = start + i / rate_hz / speed + rng.uniform(0.0, jitter_s)
            time.sleep(max(0.0, due - time.monotonic()))
        line = b"not,a,frame\n" if i in garbled else encode_frame(i / rate_hz, row)
        sock.sendall(line)
        sent += 1
    return sent


def address_arg(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit():
        raise argparse.ArgumentTypeError(f"{text!r}: give HOST:PORT, e.g. 127.0.0.1:9870")
    return host or "127.0.0.1", int(port)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m pgmt.teleop.send",
                                description=__doc__.split("\n\n")[0])  # fmt: skip
    p.add_argument("clip", help="a clip file (LAFAN1-G1 CSV or a pgmt/BeyondMimic npz)")
    p.add_argument("--to", type=address_arg, required=True, metavar="HOST:PORT")
    p.add_argument("--rate", type=float, default=None, help="rows per second (default: the file's)")
    p.add_argument("--speed", type=float, default=1.0, help="1: real time; 0: no pacing")
    p.add_argument("--drop", type=float, default=0.0, help="share of rows not sent")
    p.add_argument("--jitter", type=float, default=0.0, help="send delay up to S seconds")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    from pgmt.motion.formats import MotionFormatError

    try:
        rows, rate = clip_rows(args.clip, args.rate)
    except MotionFormatError as err:
        print(f"pgmt.teleop.send: {err}", file=sys.stderr)
        return 2
    try:
        sock = socket.create_connection(args.to, timeout=5.0)
    except OSError as err:
        print(f"pgmt.teleop.send: cannot connect to {args.to[0]}:{args.to[1]}: "
              f"{err.strerror or err}; is the receiver listening?", file=sys.stderr)  # fmt: skip
        return 2
    with sock:
        try:
            sent = replay(sock, rows, rate, args.speed, args.drop, args.jitter, args.seed)
        except OSError as err:
            print(f"pgmt.teleop.send: the receiver went away: {err}", file=sys.stderr)
            return 1
    print(f"sent {sent} of {len(rows)} rows at {rate:g} Hz")
    return 0


if __name__ == "__main__":
    sys.exit(main())
