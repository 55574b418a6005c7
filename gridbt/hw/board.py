"""`BoardBase`: a `Base` that exchanges I/O-board frames with the robot in a background thread.

The serial board (ea09_serial.py) and OpenRobotinoAPI 1 over TCP (api1.py) carry the same
47-byte requests and 101-byte replies; what differs is only the transport, which a
subclass supplies (`_exchange`, `_send_final`, `_close_link`, `link`). Everything else is
here: one exchange per cycle, the set-point watchdog, odometry from the encoder positions
(taken in the velocity's sense), a latched error when the link fails or stays silent, and
a zero request on close.
"""

from __future__ import annotations

import threading

from gridbt.errors import BaseError
from gridbt.hw.ea09 import Reply, decode_reply, encode_request
from gridbt.hw.interfaces import Clock, Pose, SensorFrame, Velocity, WallClock
from gridbt.hw.liveness import stale_reading
from gridbt.hw.setpoints import checked_rpm, checked_velocity
from gridbt.kinematics import DEFAULT_GEOMETRY, Odometry, OmniGeometry, robot_velocity, wheel_rpm


class BoardBase:
    """Sensors in, motor set-points out, through a board frame exchange once per cycle.

    `read()` returns the newest SensorFrame at once; `set_velocity` must be refreshed within
    `watchdog_ms` or the motors get zero. A link error, or no valid reply for `silent_ms`,
    latches a BaseError that the next `read()`/`set_velocity()` raises; from then on only
    zero set-points are sent. `stop()` and `close()` never raise.
    """

    def __init__(
        self,
        *,
        cycle_ms: float,
        clock: Clock | None,
        watchdog_ms: float,
        silent_ms: float,
        geometry: OmniGeometry = DEFAULT_GEOMETRY,
        start_pose: Pose | None = None,
        digital_outputs: int = 0,
    ) -> None:
        self.cycle_s = cycle_ms / 1000.0
        self.clock: Clock = clock or WallClock()
        self.watchdog_s = watchdog_ms / 1000.0
        self.silent_s = silent_ms / 1000.0
        #: a reading older than this is an error: the thread latches silence by then
        self.max_age_s = self.silent_s + 2 * self.cycle_s
        self.geometry = geometry
        self.digital_outputs = digital_outputs
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._first = threading.Event()
        self._odom = Odometry(geometry)
        self._odom.reset(start_pose or Pose())
        self._set: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._set_rpm = False  # _set holds motor rpm (wheel check) instead of a velocity
        self._set_at = -1e9
        self._error: BaseError | None = None
        self._frame: SensorFrame | None = None
        self.last_reply: Reply | None = None
        self.last_reply_bytes: bytes | None = None
        self._frames_ok = 0
        self._closed = False
        self._last_ok = 0.0
        self._thread: threading.Thread | None = None

    # -- for subclasses --
    @property
    def link(self) -> str:
        """What the robot link is, for messages ('I/O board on /dev/ttyUSB0')."""
        raise NotImplementedError

    def _exchange(self, request: bytes, deadline: float) -> bytes | None:
        """Send one request; return the reply frame that came by `deadline` (or None).
        Raise BaseError when the link itself failed."""
        raise NotImplementedError

    def _send_final(self, request: bytes) -> None:
        """Send the last (zero) request without waiting for a reply; never raise."""
        raise NotImplementedError

    def _close_link(self) -> None:
        """Release the transport; never raise."""
        raise NotImplementedError

    def _silent_message(self) -> str:
        return f"{self.link}: no reply for {self.silent_s * 1000:.0f} ms"

    @property
    def bad_frames(self) -> int:
        """Replies dropped because they were malformed."""
        return 0

    def _start(self, name: str) -> None:
        """Start the exchange thread and wait for the first reply (or raise and close)."""
        self._last_ok = self.clock.now()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()
        if not self._first.wait(self.silent_s + 10 * self.cycle_s + 0.5) or self._frame is None:
            err = self._error
            self.close()
            raise err or BaseError(self._silent_message())

    # -- Base protocol --
    def read(self) -> SensorFrame:
        """The newest sensor frame (never blocks); raises the latched BaseError, and a
        BaseError when the newest reading is older than `max_age_s` (the exchange stalled)
        or the exchange thread is gone."""
        with self._lock:
            if self._error is None and self._frame is not None:
                self._error = stale_reading(self.link, self.clock.now() - self._frame.stamp,
                                            self.max_age_s, self._thread, self._closed)
            if self._error is not None:
                raise self._error
            assert self._frame is not None
            return self._frame

    def set_velocity(self, vx: float, vy: float, omega: float) -> None:
        """Command a robot velocity (mm/s, deg/s); must be refreshed within the watchdog.
        A non-finite or out-of-range value raises BaseError and changes nothing."""
        self._command(checked_velocity(self.link, vx, vy, omega), rpm=False)

    def set_motor_rpm(self, rpm0: float, rpm1: float, rpm2: float) -> None:
        """Command the three motors directly (rpm; `hw check --wheels`), same watchdog."""
        self._command(checked_rpm(self.link, rpm0, rpm1, rpm2), rpm=True)

    def _command(self, values: tuple[float, float, float], rpm: bool) -> None:
        with self._lock:
            if self._error is not None:
                raise self._error
            self._set, self._set_rpm = values, rpm
            self._set_at = self.clock.now()

    def set_output(self, n: int, on: bool) -> None:
        """Switch digital output n (0-7); the next request (sent at once) carries it."""
        if not 0 <= n <= 7:
            raise ValueError(f"digital output {n} is not 0-7")
        with self._lock:
            mask = self.digital_outputs | (1 << n) if on else self.digital_outputs & ~(1 << n)
            self.digital_outputs = mask & 0xFF
        self._wake.set()

    def stop(self) -> None:
        """Zero velocity now: the next request (sent at once) asks for zero speed."""
        with self._lock:
            self._set, self._set_rpm = (0.0, 0.0, 0.0), False
            self._set_at = -1e9
        self._wake.set()

    def close(self) -> None:
        """Stop the exchange thread, send a zero request, close the link (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self.stop()
        self._stopping.set()
        self._wake.set()
        if (self._thread is not None and self._thread.is_alive()
                and threading.current_thread() is not self._thread):
            self._thread.join(timeout=2.0)
        self._send_final(encode_request((0.0, 0.0, 0.0), self.digital_outputs))
        self._close_link()

    def __enter__(self) -> BoardBase:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def frames_ok(self) -> int:
        """Valid replies received."""
        return self._frames_ok

    # -- the exchange thread --
    def _command_rpm(self, now: float) -> tuple[float, float, float]:
        with self._lock:
            if self._error is not None or now - self._set_at > self.watchdog_s:
                return (0.0, 0.0, 0.0)
            values, rpm = self._set, self._set_rpm
        return values if rpm else wheel_rpm(*values, self.geometry)

    def _latch(self, error: BaseError) -> None:
        with self._lock:
            if self._error is None:
                self._error = error
        self._first.set()

    def _run(self) -> None:
        next_t = self.clock.now()
        while not self._stopping.is_set():
            now = self.clock.now()
            request = encode_request(self._command_rpm(now), self.digital_outputs)
            try:
                frame = self._exchange(request, now + self.cycle_s)
                if frame is not None:
                    self._accept(frame)
            except BaseError as exc:
                self._latch(exc)
                return
            except Exception as exc:  # noqa: BLE001 - a dying thread must not go unnoticed
                self._latch(BaseError(f"{self.link}: exchange failed: "
                                      f"{type(exc).__name__}: {exc}"))
                return
            if self.clock.now() - self._last_ok > self.silent_s:
                self._latch(BaseError(self._silent_message()))
            next_t = max(next_t + self.cycle_s, self.clock.now())
            remaining = next_t - self.clock.now()
            if remaining > 0 and self._wake.wait(remaining):
                self._wake.clear()
                next_t = self.clock.now()

    def _accept(self, frame: bytes) -> None:
        reply = decode_reply(frame)
        now = self.clock.now()
        vx, vy, w = robot_velocity(*reply.rpm, geom=self.geometry)
        with self._lock:
            pose = self._odom.update_ticks(reply.motor_ticks)
            self._frames_ok += 1
            self._last_ok = now
            self.last_reply, self.last_reply_bytes = reply, frame
            self._frame = SensorFrame(
                stamp=now, odometry=pose, velocity=Velocity(vx, vy, w), bumper=reply.bumper,
                distances_m=reply.distances_m, battery_v=reply.battery_v,
                extra={
                    "firmware": reply.firmware_text, "current_a": reply.current_a,
                    "motor_current_a": reply.motor_current_a, "motor_rpm": reply.rpm,
                    "motor_ticks": reply.motor_ticks, "encoders": reply.position,
                    "digital_inputs": reply.digital_inputs, "analog_v": reply.analog_v,
                    "board_time": reply.time, "distances_v": reply.distances_v,
                    "frames_ok": self._frames_ok, "frames_bad": self.bad_frames,
                },
            )
        self._first.set()
