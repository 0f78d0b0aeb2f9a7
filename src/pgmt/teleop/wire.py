"""The stream's wire format: one frame per text line, comma-separated decimal numbers::

    t, x, y, z, qx, qy, qz, qw, q_0, ..., q_28

``t`` is the sender's clock (s, increasing), then a LAFAN1-G1 CSV row (`pgmt.motion.formats`):
root position (m, world), root quaternion x y z w, the 29 joint angles (rad) in the order of
``pgmt.robot.JOINT_NAMES``. Text keeps the stream readable with ``nc`` and the row identical
to the file's.
"""

from __future__ import annotations

import math

import numpy as np

from pgmt.motion.formats import NUM_JOINTS

ROW_WIDTH = 7 + NUM_JOINTS
"""values of one row after the timestamp (the LAFAN1-G1 CSV row)"""
MAX_LINE_BYTES = 4096
"""a longer line is malformed (a frame is under 1 KB)"""
QUAT_NORM_TOLERANCE = 0.05
"""how far from 1 the root quaternion's norm may be (it is renormalised)"""


class FrameError(ValueError):
    """A line that is not a frame; the message says what is wrong with it."""


def encode_frame(t_s: float, row: np.ndarray) -> bytes:
    """The line of ``row [36]`` (LAFAN1-G1 layout) sent at ``t_s`` seconds."""
    row = np.asarray(row, dtype=np.float64).reshape(-1)
    if row.shape[0] != ROW_WIDTH:
        raise FrameError(f"a row has {ROW_WIDTH} values (root xyz, quaternion x y z w, "
                         f"{NUM_JOINTS} joint angles), not {row.shape[0]}")  # fmt: skip
    return (",".join(format(float(v), ".9g") for v in (t_s, *row)) + "\n").encode("ascii")


def decode_frame(line: bytes) -> tuple[float, np.ndarray]:
    """``(t_s, row [36])`` of one line (float64; the quaternion renormalised, x y z w)."""
    if len(line) > MAX_LINE_BYTES:
        raise FrameError(f"a line of {len(line)} bytes; a frame is one line under "
                         f"{MAX_LINE_BYTES}")  # fmt: skip
    try:
        text = line.decode("ascii").strip()
    except UnicodeDecodeError:
        raise FrameError("not ASCII text; a frame is comma-separated decimal numbers") from None
    parts = text.split(",")
    if len(parts) != 1 + ROW_WIDTH:
        raise FrameError(f"{len(parts)} values; a frame has {1 + ROW_WIDTH}: time (s), root "
                         f"xyz, root quaternion x y z w, {NUM_JOINTS} joint angles")  # fmt: skip
    values = np.empty(len(parts))
    for i, p in enumerate(parts):
        try:
            values[i] = float(p)
        except ValueError:
            raise FrameError(f"value {i} is {p.strip()[:20]!r}, not a number") from None
        if not math.isfinite(values[i]):
            raise FrameError(f"value {i} is {p.strip()}; every value must be finite")
    row = values[1:]
    norm = float(np.linalg.norm(row[3:7]))
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        raise FrameError(f"the root quaternion (values 4-7) has norm {norm:.3g}; send a unit "
                         "quaternion x y z w")  # fmt: skip
    row[3:7] /= norm
    return float(values[0]), row
