"""The I/O board on a pseudo-terminal: the serial link a PC wired to the board sees.

Answers each complete request at once with the board model's reply, and, like the
published firmware, keeps the last set-point for as long as no request comes (no stop on
silence unless `board_stop_ms` is given). Faults for tests:
`silent` (requests read, nothing answered), `garbage_replies` (random bytes instead of
every reply), `inject_garbage(bytes)`, `drop_bytes(n)` (a shortened reply), and `close()`
(the cable pulled: the pty goes away).
"""

from __future__ import annotations

import errno
import os
import random
import select
import threading
import tty
from collections.abc import Sequence

from gridbt.hw.emulators.ioboard import (
    BoardModel,
    BoardRequest,
    BoardState,
    SensorsProvider,
    WheelsCallback,
    ir_volts,
)


class _RequestSplitter:
    """Finds 47-byte REC…rec requests in the serial byte stream, skipping garbage."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.bad = 0

    def feed(self, data: bytes) -> list[bytes]:
        self.buf += data
        out: list[bytes] = []
        while True:
            start = self.buf.find(b"REC")
            if start < 0:
                del self.buf[:max(0, len(self.buf) - 2)]
                return out
            del self.buf[:start]
            if len(self.buf) < 47:
                return out
            if self.buf[44:47] == b"rec":
                out.append(bytes(self.buf[:47]))
                del self.buf[:47]
            else:
                self.bad += 1
                del self.buf[:1]


class Ea09Emulator:
    """Plays the I/O board on a pty; `port` is the device path to hand to EA09Base.

    Like the published firmware, the motors keep the last set-point when requests stop
    (its 200 ms silence stop is commented out in every published branch);
    `board_stop_ms` emulates a board that has one.
    """

    def __init__(
        self,
        *,
        firmware: int = 670,
        version: tuple[int, int, int] = (1, 4, 0),
        battery_v: float = 24.0,
        current_a: float = 0.8,
        bumper: bool = False,
        distances_m: Sequence[float] | None = None,
        digital_inputs: int = 0xFF,
        encoder_sign: int = -1,
        on_wheels: WheelsCallback | None = None,
        sensors: SensorsProvider | None = None,
        board_stop_ms: float | None = None,
    ) -> None:
        self.model = BoardModel(
            BoardState(firmware=firmware, version=version, battery_v=battery_v, current_a=current_a,
                       bumper=bumper, digital_inputs=digital_inputs,
                       encoder_sign=encoder_sign),
            on_wheels=on_wheels, sensors=sensors, motor_timeout_ms=board_stop_ms)
        if distances_m is not None:
            self.set_distances_m(distances_m)
        self.silent = False
        #: every reply replaced by random bytes of the same length (a board gone mad)
        self.garbage_replies = False
        self._rng = random.Random(9)
        self._lock = threading.Lock()
        self._splitter = _RequestSplitter()
        self._garbage = b""
        self._drop: list[int] = []
        self.replies_sent = 0
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- life cycle --
    def start(self) -> Ea09Emulator:
        """Start answering requests in a background thread."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="ea09-emulator", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        """Stop the thread and close the pty (idempotent): to the PC, the cable is pulled."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self._master = self._slave = -1

    def __enter__(self) -> Ea09Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- what the test sees and sets --
    @property
    def state(self) -> BoardState:
        """The reported state (battery, bumper, distances, firmware, …), settable."""
        return self.model.state

    @property
    def requests(self) -> list[BoardRequest]:
        """Every request received so far (oldest first)."""
        return self.model.requests

    @property
    def raw_requests(self) -> list[bytes]:
        """The 47-byte frames received."""
        return self.model.raw_requests

    @property
    def request_times(self) -> list[float]:
        """time.monotonic() of each recorded request."""
        return self.model.request_times

    @property
    def last_request(self) -> BoardRequest | None:
        """The newest request, or None."""
        return self.model.last_request

    @property
    def positions(self) -> tuple[int, int, int]:
        """Encoder ticks in the velocity's sense."""
        return self.model.positions

    @property
    def bad_frames(self) -> int:
        """Requests dropped for bad framing."""
        return self._splitter.bad

    def set_distances_m(self, metres: Sequence[float]) -> None:
        """Show these 9 distances (through the IR sensor curve)."""
        self.set_distances_v([ir_volts(m) for m in metres])

    def set_distances_v(self, volts: Sequence[float]) -> None:
        """Set the 9 IR sensor voltages."""
        if len(volts) != 9:
            raise ValueError(f"expected 9 distance sensor values, got {len(volts)}")
        self.model.state.distances_v = tuple(float(v) for v in volts)

    def inject_garbage(self, data: bytes) -> None:
        """Send these bytes before the next reply."""
        with self._lock:
            self._garbage += data

    def drop_bytes(self, n: int = 10, replies: int = 1) -> None:
        """Leave `n` bytes out of the middle of each of the next `replies` replies."""
        with self._lock:
            self._drop.extend([n] * replies)

    # -- the board --
    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._master], [], [], 0.02)
            except (OSError, ValueError):
                return
            if not ready:
                self.model.idle()
                continue
            try:
                data = os.read(self._master, 4096)
            except BlockingIOError:
                continue
            except OSError:
                return
            for frame in self._splitter.feed(data):
                reply = self.model.handle(frame)
                if not self.silent:
                    self._send(reply)

    def _send(self, reply: bytes) -> None:
        if self.garbage_replies:
            reply = bytes(self._rng.randrange(256) for _ in range(len(reply)))
        with self._lock:
            if self._drop:
                n = self._drop.pop(0)
                reply = reply[:40] + reply[40 + n:]
            out, self._garbage = self._garbage + reply, b""
        try:
            os.write(self._master, out)
        except OSError as exc:  # nobody reading: drop rather than block
            if exc.errno not in (errno.EAGAIN, errno.EIO):
                raise
        self.replies_sent += 1
