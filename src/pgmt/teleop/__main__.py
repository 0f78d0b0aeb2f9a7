"""``python -m pgmt.teleop CHECKPOINT --listen HOST:PORT [--latency S] [--duration S]
[--seed N] [--connect-timeout S] [--idle-timeout S]``: track a live stream of retargeted G1
frames (`pgmt.teleop.wire`) with a checkpoint's policy in simulation, and print how it went."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pgmt.teleop.send import address_arg


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m pgmt.teleop", description=__doc__.split(":")[0])
    p.add_argument("checkpoint", help="a training checkpoint ('checkpoint=PATH' works too)")
    p.add_argument("--listen", type=address_arg, default=("127.0.0.1", 9870), metavar="HOST:PORT",
                   help="where the sender connects (default 127.0.0.1:9870)")  # fmt: skip
    p.add_argument("--latency", type=float, default=0.1,
                   help="seconds of frames buffered before the first step: the jitter the "
                        "stream absorbs, and the future the policy sees (default 0.1)")  # fmt: skip
    p.add_argument("--duration", type=float, default=600.0, help="longest run (s)")
    p.add_argument("--seed", type=int, default=0, help="episode seed (randomisation draws)")
    p.add_argument("--connect-timeout", type=float, default=60.0,
                   help="seconds to wait for the sender's first frames")  # fmt: skip
    p.add_argument("--idle-timeout", type=float, default=2.0,
                   help="end the run after waiting this long (s) on a frame that does not come")  # fmt: skip
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from pgmt.play import PlayError, load_training_state
    from pgmt.teleop.receiver import FrameReceiver
    from pgmt.teleop.session import TeleopError, TeleopSession

    if args.latency < 0 or args.duration <= 0:
        print("pgmt.teleop: --latency must be >= 0 and --duration > 0", file=sys.stderr)
        return 2
    try:
        state = load_training_state(Path(args.checkpoint.removeprefix("checkpoint=")))
        session = TeleopSession(state, args.seed)  # before listening: no frame waits on it
        with FrameReceiver(*args.listen) as receiver:
            host, port = receiver.address
            print(f"listening on {host}:{port}; send with 'python -m pgmt.teleop.send CLIP "
                  f"--to {host}:{port}'", flush=True)  # fmt: skip
            report = session.run(receiver, args.latency, args.duration, args.connect_timeout,
                                 args.idle_timeout)  # fmt: skip
    except (PlayError, TeleopError, OSError) as err:
        print(f"pgmt.teleop: {err}", file=sys.stderr)
        return 2
    print(report.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
