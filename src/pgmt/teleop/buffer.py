"""Rows at the sender's times to rows at the control rate (the jitter buffer's resampling)."""

from __future__ import annotations

import bisect

import numpy as np

from pgmt import quat_np as rot

_EPS_S = 1e-9  # times closer than this are one time (the wire prints 9 significant digits)


class JitterBuffer:
    """Timestamped LAFAN1-G1 rows (any rate; late, repeated or out of order) to rows at the
    control rate.

    Frame ``k`` lies at sender time ``t_0 + k·dt`` (``t_0``: the first row's time) and is
    interpolated between the rows either side (root position and joint angles linearly, the
    root orientation by slerp), as a clip file is resampled. It is made once a row at or after
    its time has arrived. A row no newer than the last frame made comes too late to change
    anything: it is dropped and counted in ``late``; a repeated time is dropped (``repeated``).
    """

    def __init__(self, dt: float) -> None:
        self.dt = float(dt)
        self.t0: float | None = None
        self.made = 0
        """frames made so far (the index of the next one)"""
        self.late = 0
        self.repeated = 0
        self._times: list[float] = []  # sorted; rows still needed for frames to come
        self._rows: list[np.ndarray] = []

    def frame_time(self, k: int) -> float:
        """Sender time (s) of frame ``k``."""
        return self.t0 + k * self.dt

    def add(self, t_s: float, row: np.ndarray) -> bool:
        """Take one row ``[36]`` sent at ``t_s``; False if it was dropped (late or repeated)."""
        if self.t0 is None:
            self.t0 = float(t_s)
        if self.made > 0 and t_s <= self.frame_time(self.made - 1) + _EPS_S:
            self.late += 1
            return False
        i = bisect.bisect_left(self._times, t_s - _EPS_S)
        if i < len(self._times) and abs(self._times[i] - t_s) <= _EPS_S:
            self.repeated += 1
            return False
        self._times.insert(i, float(t_s))
        self._rows.insert(i, np.asarray(row, dtype=np.float64))
        return True

    def take(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Every frame that can be made now, oldest first: root position ``[T, 3]``, root
        quaternion ``[T, 4]`` (w x y z), joint angles ``[T, 29]``; None if none can."""
        if self.t0 is None:
            return None
        out = []
        times = self._times
        while times and self.frame_time(self.made) <= times[-1] + _EPS_S:
            tau = self.frame_time(self.made)
            i = max(bisect.bisect_right(times, tau + _EPS_S) - 1, 0)  # the row at or before
            r0 = self._rows[i]
            if abs(times[i] - tau) <= _EPS_S or i + 1 == len(times):
                out.append(_split(r0))
            else:
                a = (tau - times[i]) / (times[i + 1] - times[i])
                p0, q0, j0 = _split(r0)
                p1, q1, j1 = _split(self._rows[i + 1])
                out.append((p0 + a * (p1 - p0), rot.quat_slerp(q0, q1, np.asarray(a)),
                            j0 + a * (j1 - j0)))  # fmt: skip
            self.made += 1
        # rows before the one at or before the next frame's time are never read again
        keep = bisect.bisect_right(times, self.frame_time(self.made) + _EPS_S) - 1
        if keep > 0:
            del times[:keep], self._rows[:keep]
        if not out:
            return None
        pos, quat, joints = (np.stack(parts) for parts in zip(*out, strict=True))
        return pos, quat, joints


def _split(row: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A LAFAN1-G1 row as root position, root quaternion w x y z, joint angles."""
    return row[0:3], row[[6, 3, 4, 5]], row[7:]
