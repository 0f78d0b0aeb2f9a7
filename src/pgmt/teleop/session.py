"""The teleoperation loop: a checkpoint's policy in the matched evaluation's env, its reference
a `StreamSource` fed from a `FrameReceiver`, one control step per ``dt`` of wall time.

Latency: the loop starts once ``latency_s`` of frames have arrived, so with a sender in real
time the stream holds about that much of its future at every step: the policy sees its true
future reference up to that offset and the newest frame held beyond it (a frame is made once
the row after it has come, so about one sender period less; 0.35 s at 30 Hz shows all five
future frames, the farthest 0.3 s ahead). A step whose own frame has not arrived (a late or lost packet) holds
the newest frame and counts as held; the stream catches up when rows come again.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import torch

from pgmt import robot
from pgmt.envs.reference import StreamSource
from pgmt.stream.frames import FrameProcessor
from pgmt.stream.run import TrackingRecord, stream_env, track
from pgmt.teleop.buffer import JitterBuffer
from pgmt.teleop.receiver import FrameReceiver


class TeleopError(RuntimeError):
    """The stream could not be started (no sender, no frame); the message names the fix."""


class StreamFeed:
    """Receiver → jitter buffer → frame processor → stream source, pulled once a step."""

    def __init__(self, receiver: FrameReceiver, stream: StreamSource, fps: float) -> None:
        self.receiver = receiver
        self.stream = stream
        self.buffer = JitterBuffer(1.0 / fps)
        self.processor = FrameProcessor(fps)
        self.last_frame_time = time.monotonic()

    def pull(self) -> int:
        """Move what arrived into the stream; returns the frames appended."""
        ended = self.receiver.closed.is_set()  # before the poll: every row sent is drained
        for t_s, row in self.receiver.poll():
            self.buffer.add(t_s, row)
        rows = self.buffer.take()
        if rows is not None:
            self.processor.add(*rows)
        frames = self.processor.take(final=ended)
        n = 0
        if frames is not None:
            self.stream.append(frames)
            n = frames.joint_pos.shape[0]
            self.last_frame_time = time.monotonic()
        if ended and not self.stream.closed and self.stream.count > 0:
            self.stream.close()
        return n

    def wait_for(self, frames: int, timeout_s: float) -> None:
        """Pull until the stream holds ``frames`` frames or ends."""
        deadline = time.monotonic() + timeout_s
        while self.stream.count < frames and not self.stream.closed:
            if self.receiver.closed.is_set() and self.stream.count == 0:
                self.pull()
                if self.stream.count == 0:
                    why = f"{self.receiver.end_reason}; {self._errors()}"
                    raise TeleopError(f"the stream ended before its first frame ({why})")
            if time.monotonic() > deadline:
                who = ("no sender connected" if not self.receiver.connected.is_set()
                       else f"{self.stream.count} frames arrived ({self._errors()})")  # fmt: skip
                host, port = self.receiver.address
                send = f"python -m pgmt.teleop.send CLIP --to {host}:{port}"
                raise TeleopError(f"{who} within {timeout_s:g} s; start one with '{send}'")
            self.pull()
            time.sleep(0.005)

    def _errors(self) -> str:
        r = self.receiver
        last = f", last: {r.last_error}" if r.last_error else ""
        return f"{r.malformed} malformed lines{last}"


@dataclass
class TeleopReport:
    """A teleoperation run: how it tracked and what the stream went through."""

    tracking: TrackingRecord
    ended: str
    frames: int
    held_steps: int
    """steps whose own reference frame had not arrived (the newest one was held)"""
    lookahead_mean_s: float
    """mean time of future the stream held at a step (capped by what the policy reads: 0.3 s)"""
    late_rows: int
    repeated_rows: int
    malformed_lines: int
    last_error: str | None

    def summary(self) -> str:
        t = self.tracking
        lines = [
            f"{t.steps} steps ({self.ended}); {self.frames} frames, "
            f"{self.held_steps} steps held, mean look-ahead {self.lookahead_mean_s:.3f} s",
            f"body position error {t.body_pos_error_m:.4f} m, joint error "
            f"{t.joint_error_rad:.4f} rad (RMS)",
            f"stream: {self.late_rows} late rows, {self.repeated_rows} repeated, "
            f"{self.malformed_lines} malformed lines",
        ]
        if self.last_error:
            lines.append(f"last malformed line: {self.last_error}")
        return "\n".join(lines)


class TeleopSession:
    """A checkpoint's policy and env, built once, ready for streams (one `run` each).

    Build it before the sender starts: frames that arrive while it builds would all count as
    look-ahead of the first steps."""

    def __init__(self, state: dict, seed: int = 0) -> None:
        from pgmt.build import load_eval_policy
        from pgmt.robot import load_g1_model
        from pgmt.runconfig import parse_saved

        trained = parse_saved(state["config"])
        self.dt = float(load_g1_model().opt.timestep) * trained.env.decimation
        self.fps = 1.0 / self.dt
        if abs(self.fps - trained.motion.fps) > 1e-6:
            raise TeleopError(
                f"the checkpoint's control rate is {self.fps:g} Hz and its motion rate "
                f"{trained.motion.fps:g} Hz; a stream needs one frame a control step"
            )
        self.seed = seed
        self.stream = StreamSource(trained.env.num_future, robot.NUM_BODIES, robot.NUM_JOINTS)
        self.env, self._tile = stream_env(state, self.fps, self.stream, seed)
        self.policy = load_eval_policy(state, self.env)

    def run(
        self,
        receiver: FrameReceiver,
        latency_s: float = 0.1,
        max_seconds: float = 600.0,
        connect_timeout_s: float = 30.0,
        idle_timeout_s: float = 2.0,
        pace: bool = True,
    ) -> TeleopReport:
        """Track ``receiver``'s stream until it ends, the robot falls, the run waits on a frame
        that has not come for ``idle_timeout_s`` or ``max_seconds`` pass. ``pace=False`` steps as fast as it can (the
        frames must then be there in time: a replay sent in full before the run)."""
        stream, dt = self.stream, self.dt
        stream.clear()
        one = torch.zeros(1, dtype=torch.long)  # env 0: the stream from frame 0
        self.env.set_episode_specs(one, one, one, one + self.seed, **self._tile)
        feed = StreamFeed(receiver, stream, self.fps)
        feed.wait_for(1 + round(latency_s * self.fps), connect_timeout_s)
        start = time.monotonic()  # step k is due k·dt after the latency's frames are in
        counts = {"held": 0, "ahead": 0}
        ended = [f"--duration {max_seconds:g} s reached"]

        def before_step(k: int) -> bool:
            if pace:
                time.sleep(max(0.0, start + k * dt - time.monotonic()))
            feed.pull()
            due = k + 1  # the frame the env reads after this step
            if stream.closed and due > stream.newest:
                ended[0] = f"the stream ended ({receiver.end_reason})"
                return False
            starved = stream.newest < due  # this step's frame has not arrived: hold
            if starved and time.monotonic() - feed.last_frame_time > idle_timeout_s:
                ended[0] = f"no frame for {idle_timeout_s:g} s"
                return False
            counts["held"] += int(starved)
            counts["ahead"] += min(max(stream.newest - due, 0), int(stream.offsets[-1]))
            return True

        record = track(self.env, self.policy, round(max_seconds / dt), before_step)
        if record.fell:
            ended[0] = "the robot fell"
        return TeleopReport(
            tracking=record, ended=ended[0], frames=stream.count, held_steps=counts["held"],
            lookahead_mean_s=counts["ahead"] / max(record.steps, 1) * dt,
            late_rows=feed.buffer.late, repeated_rows=feed.buffer.repeated,
            malformed_lines=receiver.malformed, last_error=receiver.last_error,
        )  # fmt: skip


def run_teleop(state: dict, receiver: FrameReceiver, seed: int = 0, **run) -> TeleopReport:
    """`TeleopSession` ``(state, seed).run(receiver, **run)``."""
    return TeleopSession(state, seed).run(receiver, **run)
