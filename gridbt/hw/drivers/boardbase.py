"""`BoardBase`: a `Base` that exchanges I/O-board frames with the robot in a background thread.

The serial board (ea09_serial.py) and OpenRobotinoAPI 1 over TCP (api1.py) carry the same
47-byte requests and 101-byte replies; what differs is only the transport, which a
subclass supplies (`_exchange`, `_send_final`, `_close_link`, `link`). Everything else is
here: one exchange per cycle, the set-point watchdog, odometry from the encoder positions
(taken in the velocity's sense), a latched error when the link fails or stays silent, and
a zero request on close; the thread that runs it is `liveness.BackgroundLink`'s.
"""

from __future__ import annotations

from gridbt.control.kinematics import (
    DEFAULT_GEOMETRY,
    Odometry,
    OmniGeometry,
    robot_velocity,
    wheel_rpm,
)
from gridbt.errors import BaseError
from gridbt.hw.drivers.ea09 import Reply, decode_reply, encode_request
from gridbt.hw.drivers.liveness import BackgroundLink
from gridbt.hw.drivers.setpoints import checked_rpm, checked_velocity
from gridbt.hw.interfaces import Clock, Pose, SensorFrame, Velocity

#: the fastest a request can ask a motor to turn (speed byte 255 × 27 rpm) and the slack
#: allowed on top of it between two replies, encoder ticks
MAX_RPM = 255 * 27.0
MAX_TICK_SLACK = 200


class BoardBase(BackgroundLink):
    """Sensors in, motor set-points out, through a board frame exchange once per cycle.

    The thread, `read()`, `stop()` and `close()` are BackgroundLink's; this class is what
    one exchange does and what a board link sends last.

    `read()` returns the newest SensorFrame at once; `set_velocity` must be refreshed within
    `watchdog_ms` or the motors get zero. A link error, or no valid reply for `silent_ms`,
    latches a BaseError that the next `read()`/`set_velocity()` raises; from then on only
    zero set-points are sent. `stop()` and `close()` never raise.
    """

    _activity = "exchange"
    # silence is not the end: the thread keeps sending zero requests (and taking in any
    # reply) until close; only a failed link (BaseError from `_exchange`) ends it
    _stop_when_silent = False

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
        cycle_s, silent_s = cycle_ms / 1000.0, silent_ms / 1000.0
        # a reading older than silent + 2 cycles is an error: the thread latches silence by then
        super().__init__(cycle_s=cycle_s, silent_s=silent_s, max_age_s=silent_s + 2 * cycle_s,
                         first_wait_s=silent_s + 10 * cycle_s + 0.5, join_timeout_s=2.0,
                         clock=clock)
        self.watchdog_s = watchdog_ms / 1000.0
        self.geometry = geometry
        self.digital_outputs = digital_outputs
        self._odom = Odometry(geometry)
        self._odom.reset(start_pose or Pose())
        self._set: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._set_rpm = False  # _set holds motor rpm (wheel check) instead of a velocity
        self._set_at = -1e9
        self.last_reply: Reply | None = None
        self.last_reply_bytes: bytes | None = None
        self._frames_ok = 0
        self._last_ticks: tuple[tuple[int, int, int], float] | None = None

    # -- for subclasses (and `link`, see BackgroundLink) --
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

    def _zero_setpoint(self) -> None:
        """No velocity nor motor speed, and no watchdog time left."""
        self._set, self._set_rpm = (0.0, 0.0, 0.0), False
        self._set_at = -1e9

    def _finish(self) -> None:
        """The last request asks for zero speed; then the transport is released."""
        self._send_final(encode_request((0.0, 0.0, 0.0), self.digital_outputs))
        self._close_link()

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

    def _cycle(self, now: float) -> None:
        """One exchange: the set-point (zero once the watchdog ran out or an error is
        latched) out, the reply, if one came within the cycle, taken in."""
        request = encode_request(self._command_rpm(now), self.digital_outputs)
        frame = self._exchange(request, now + self.cycle_s)
        if frame is not None:
            self._accept(frame)

    def _check_encoders(self, ticks: tuple[int, int, int], now: float) -> None:
        """A jump no motor can turn between two replies is an error naming the link (a
        wheel at the fastest speed the request can ask, 255·27 rpm, over the time since the
        last reply, with MAX_TICK_SLACK to spare)."""
        last = self._last_ticks
        self._last_ticks = (ticks, now)
        if last is None:
            return
        before, at = last
        dt = max(now - at, self.cycle_s)
        reach = MAX_RPM / 60.0 * self.geometry.ticks_per_rev * dt + MAX_TICK_SLACK
        for i, (a, b) in enumerate(zip(before, ticks)):
            if abs(b - a) > reach:
                raise BaseError(f"{self.link}: encoder {i} jumped {b - a:+d} ticks in "
                                f"{dt * 1000:.0f} ms (farther than a motor turns: at most "
                                f"{reach:.0f})")

    def _check_spi(self, reply: Reply, frame: bytes) -> None:
        """Misc-in bits 2-3 of a slave are the board's SPI error flags (the EA05 master sets
        them when a slave's start or stop sequence came back wrong): that slave's block is
        not what the slave measured, so the link is in error, naming the board."""
        if not reply.spi_errors:
            return
        with self._lock:
            self.last_reply, self.last_reply_bytes = reply, frame
        board = "EA09" if reply.is_ea09 else f"EA05 (firmware {reply.firmware_text})"
        slaves = ", ".join(f"slave {i} ({f'motor {i}' if i < 3 else 'power output'})"
                           for i in reply.spi_errors)
        raise BaseError(f"{self.link}: the {board} I/O board reports an SPI error on "
                        f"{slaves} (misc-in bits 2-3): its readings are not the slave's; "
                        "power the robot off and on, then run `gridbt hw check --raw`")

    def _accept(self, frame: bytes) -> None:
        reply = decode_reply(frame)
        self._check_spi(reply, frame)
        now = self.clock.now()
        self._check_encoders(reply.motor_ticks, now)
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
                    "firmware_version": reply.version if reply.is_ea09 else None,
                    "motor_current_a": reply.motor_current_a, "motor_rpm": reply.rpm,
                    "motor_ticks": reply.motor_ticks, "encoders": reply.position,
                    "digital_inputs": reply.digital_inputs, "analog_v": reply.analog_v,
                    "board_time": reply.time, "distances_v": reply.distances_v,
                    "frames_ok": self._frames_ok, "frames_bad": self.bad_frames,
                },
            )
        self._first.set()
