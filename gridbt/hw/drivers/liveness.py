"""Is a background link still alive? `BackgroundLink`, the thread skeleton every base with an
exchange thread shares, and `stale_reading`, the check it makes before it hands out its
newest reading.

The I/O board (`board.BoardBase`: serial and OpenRobotinoAPI 1) and the Robotino 4's REST
API (`rest.RestBase`) keep their link in one background thread the same way; only what
one cycle does, what goes out on close and how the link is named differ, and those are
the subclass's.
"""

from __future__ import annotations

import threading
from typing import ClassVar, Self

from gridbt.errors import BaseError
from gridbt.hw.interfaces import Clock, SensorFrame, WallClock


def stale_reading(link: str, age_s: float, max_age_s: float,
                  thread: threading.Thread | None, closed: bool,
                  what: str = "exchange") -> BaseError | None:
    """The error to latch when the newest reading is older than `max_age_s` (the `what`
    stalled) or the thread that makes readings is gone; None while all is well."""
    if age_s > max_age_s:
        return BaseError(f"{link}: newest reading is {age_s * 1000:.0f} ms old (at most "
                         f"{max_age_s * 1000:.0f} ms): the {what} has stalled")
    if thread is not None and not thread.is_alive() and not closed:
        return BaseError(f"{link}: the {what} thread stopped")
    return None


class BackgroundLink:
    """One background thread keeps the link: a cycle every `cycle_s` (at once after a
    wake-up), `read()` hands out the newest reading without blocking, and the first error
    (the link failed, or no good cycle for `silent_s`) is latched and raised from then on.

    A subclass supplies `link` and `_silent_message` (for messages), `_cycle` (one exchange
    or poll; it stores `_frame` and `_last_ok` under `_lock` and sets `_first` when a
    reading came), `_zero_setpoint` (what `stop()` clears) and `_finish` (the last words on
    close), then calls `_start` at the end of its constructor.
    """

    #: what the thread does, as messages name it ("exchange": "the exchange has stalled")
    _activity: ClassVar[str]
    #: end the thread once silence is latched (True), or keep cycling (False)
    _stop_when_silent: ClassVar[bool]

    def __init__(self, *, cycle_s: float, silent_s: float, max_age_s: float,
                 first_wait_s: float, join_timeout_s: float, clock: Clock | None) -> None:
        self.cycle_s = cycle_s
        self.silent_s = silent_s
        #: a reading older than this is an error (the thread latches silence before then)
        self.max_age_s = max_age_s
        self.clock: Clock = clock or WallClock()
        self._first_wait_s = first_wait_s  # how long `_start` waits for the first reading
        self._join_timeout_s = join_timeout_s  # how long `close` waits for the thread
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._first = threading.Event()
        self._error: BaseError | None = None
        self._frame: SensorFrame | None = None
        self._closed = False
        self._last_ok = 0.0
        self._thread: threading.Thread | None = None

    # -- for subclasses --
    @property
    def link(self) -> str:
        """What the robot link is, for messages ('I/O board on /dev/ttyUSB0')."""
        raise NotImplementedError

    def _silent_message(self) -> str:
        """The error text when no cycle succeeded for `silent_s`."""
        raise NotImplementedError

    def _cycle(self, now: float) -> None:
        """One exchange or poll, begun at `now`. Raise BaseError when the link itself
        failed (the thread latches it and ends)."""
        raise NotImplementedError

    def _zero_setpoint(self) -> None:
        """Clear the set-point so the next cycle asks for zero (called under `_lock`)."""
        raise NotImplementedError

    def _finish(self) -> None:
        """Once the thread is told to stop and joined (at most `join_timeout_s`): send the
        last (zero) set-point and release the link; never raise."""
        raise NotImplementedError

    def _start(self, name: str) -> None:
        """Start the thread named `name` and wait for the first reading; without one by
        `first_wait_s`, close and raise the latched error (or a silence error)."""
        self._last_ok = self.clock.now()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()
        if not self._first.wait(self._first_wait_s) or self._frame is None:
            err = self._error
            self.close()
            raise err or BaseError(self._silent_message())

    # -- Base protocol --
    def read(self) -> SensorFrame:
        """The newest sensor frame (never blocks); raises the latched BaseError, and a
        BaseError when the newest reading is older than `max_age_s` (the exchange or poll
        stalled) or the thread is gone."""
        with self._lock:
            if self._error is None and self._frame is not None:
                self._error = stale_reading(self.link, self.clock.now() - self._frame.stamp,
                                            self.max_age_s, self._thread, self._closed,
                                            self._activity)
            if self._error is not None:
                raise self._error
            assert self._frame is not None
            return self._frame

    def stop(self) -> None:
        """Zero velocity now: the next cycle (started at once) asks for zero."""
        with self._lock:
            self._zero_setpoint()
        self._wake.set()

    def close(self) -> None:
        """Stop the thread, then send the last zero set-point and release the link
        (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self.stop()
        self._stopping.set()
        self._wake.set()
        if (self._thread is not None and self._thread.is_alive()
                and threading.current_thread() is not self._thread):
            self._thread.join(timeout=self._join_timeout_s)
        self._finish()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the thread --
    def _latch(self, error: BaseError) -> None:
        """Keep the first error (read() and the set-points raise it) and end `_start`'s wait."""
        with self._lock:
            if self._error is None:
                self._error = error
        self._first.set()

    def _run(self) -> None:
        """Cycle until close: a BaseError or an unexpected exception ends the thread, latched;
        silence is latched, and ends it too when `_stop_when_silent`."""
        next_t = self.clock.now()
        while not self._stopping.is_set():
            now = self.clock.now()
            try:
                self._cycle(now)
            except BaseError as exc:
                self._latch(exc)
                return
            except Exception as exc:  # noqa: BLE001 - a dying thread must not go unnoticed
                self._latch(BaseError(f"{self.link}: {self._activity} failed: "
                                      f"{type(exc).__name__}: {exc}"))
                return
            if self.clock.now() - self._last_ok > self.silent_s:
                self._latch(BaseError(self._silent_message()))
                if self._stop_when_silent:
                    return
            next_t = max(next_t + self.cycle_s, self.clock.now())
            remaining = next_t - self.clock.now()
            if remaining > 0 and self._wake.wait(remaining):
                self._wake.clear()
                next_t = self.clock.now()
