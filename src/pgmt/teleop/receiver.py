"""The socket end of the stream: one sender's lines decoded into timestamped rows."""

from __future__ import annotations

import queue
import socket
import threading

import numpy as np

from pgmt.teleop.wire import MAX_LINE_BYTES, FrameError, decode_frame

_POLL_S = 0.1  # how often the background thread checks whether it was asked to stop


class FrameReceiver:
    """Listens on ``host:port`` (TCP; port 0: any free one, see ``address``) for one sender
    and decodes its lines on a background thread; `poll` hands the rows over.

    A malformed line is skipped and counted (``malformed``; ``last_error`` says what was
    wrong); empty lines are ignored. The stream ends (``closed`` set, ``end_reason`` saying
    why) when the sender closes its end, the connection fails, or `close` is called.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        try:
            self._server = socket.create_server((host, port))
        except OSError as err:
            raise OSError(f"cannot listen on {host}:{port}: {err.strerror or err}") from None
        self._server.settimeout(_POLL_S)
        self.address: tuple[str, int] = self._server.getsockname()[:2]
        self.received = 0
        self.malformed = 0
        self.last_error: str | None = None
        self.end_reason: str | None = None
        self.connected = threading.Event()
        self.closed = threading.Event()
        self._stop = threading.Event()
        self._rows: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._serve, name="pgmt-teleop-rx", daemon=True)
        self._thread.start()

    def poll(self) -> list[tuple[float, np.ndarray]]:
        """The rows decoded since the last call, in arrival order: ``(t_s, row [36])``."""
        out = []
        while True:
            try:
                out.append(self._rows.get_nowait())
            except queue.Empty:
                return out

    def close(self) -> None:
        """Stop listening and drop the connection (the stream ends)."""
        self._stop.set()
        self._thread.join(timeout=5 * _POLL_S + 1.0)
        self._server.close()

    def __enter__(self) -> FrameReceiver:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _serve(self) -> None:
        try:
            conn = self._accept()
            if conn is not None:
                with conn:
                    self._read(conn)
        finally:
            if self.end_reason is None:
                self.end_reason = "the receiver was closed"
            self.closed.set()

    def _accept(self) -> socket.socket | None:
        while not self._stop.is_set():
            try:
                conn, _ = self._server.accept()
            except TimeoutError:
                continue
            except OSError as err:
                self.end_reason = f"listening failed: {err}"
                return None
            conn.settimeout(_POLL_S)
            self.connected.set()
            return conn
        return None

    def _read(self, conn: socket.socket) -> None:
        pending = bytearray()
        line_no = 0
        skipping = False  # inside a line already reported as too long
        while not self._stop.is_set():
            try:
                chunk = conn.recv(65536)
            except TimeoutError:
                continue
            except OSError as err:
                self.end_reason = f"the connection failed: {err}"
                return
            if not chunk:
                self.end_reason = "the sender closed the connection"
                return
            pending += chunk
            while True:
                cut = pending.find(b"\n")
                if cut < 0:
                    if len(pending) > MAX_LINE_BYTES and not skipping:
                        line_no += 1
                        self._bad(line_no, FrameError(f"a line over {MAX_LINE_BYTES} bytes"))
                        skipping = True
                    if skipping:
                        pending.clear()
                    break
                line = bytes(pending[:cut])
                del pending[: cut + 1]
                if skipping:  # the end of the over-long line
                    skipping = False
                    continue
                if not line.strip():
                    continue
                line_no += 1
                try:
                    self._rows.put(decode_frame(line))
                    self.received += 1
                except FrameError as err:
                    self._bad(line_no, err)

    def _bad(self, line_no: int, err: FrameError) -> None:
        self.malformed += 1
        self.last_error = f"line {line_no}: {err}"
