"""The Robotino I/O board (EA05/EA09) over RS-232: protocol codec and a threaded `Base`.

The frame sizes, the motor blocks and most byte positions follow the published
OpenRobotinoAPI 1 sources (REC, LGPL 2.1: `rec/iocontrol/sercom/qdsa_protocol.h`); where
they are silent this module decides, and the emulator (gridbt/hw/emulators.py) uses the
same codec.

Request, 47 bytes::

    0-2    'R' 'E' 'C'
    3      master byte: bit1 shutdown, bit3 always 1 (else the EA09 ignores the PID bytes)
    4-13   block 0 (motor 0)      +0 bit0 brake off (0 forces speed 0), bits1-4 digital
    14-23  block 1 (motor 1)         outputs, bit5 relay; +1 bit1 direction (1 = positive),
    24-33  block 2 (motor 2)         bit3 reset position; +2 |speed| uint8 in encoder ticks
    34-43  block 3 (power output)    per 1/900 s (= rpm/27, clamped to 255); +3..+6 target
                                     position (0); +7..+9 KP KI KD (255 = firmware default)
    44-46  'r' 'e' 'c'

Choices: digital output n (0-7) is bit 1+n%4 of block n//4; relay r (0-1) is bit5 of
block r; the brake is released on all three motors while any of them has a non-zero
speed (a held wheel would fight the others) and applied otherwise; a zero speed carries
direction 1; the power-output block carries its PWM value in +2 and no brake bit.

Reply, 101 bytes::

    0-2    'R' 'E' 'C'
    3      system current, high 8 bits      4  its 2 low bits (bits 0-1)
    5      battery voltage, high 8 bits     6  its 2 low bits (bits 0-1)
    7-9    firmware version (major, minor, patch)
    10     digital inputs (bit n = input n)  11-13 reserved (0)
    14, 35, 56, 77   blocks 0-3, 21 bytes each:
        +0      low bits of the analogue channels +1..+4 (channel +1+k in bits 2k, 2k+1)
        +1..+8  8 analogue channels, high 8 bits
        +9      low bits of the analogue channels +5..+8 (channel +5+k in bits 2k, 2k+1)
        +10     bit0 velocity sign (1 = negative)
        +11     |speed| uint8, same unit as the request (rpm = speed·27)
        +12..+15 encoder position, int32 little endian (2000 ticks per motor revolution)
        +16     status; in block 0 bit4 = bumper
        +17..+20 uint32 LE milliseconds timer (read from block 0)
    98-100 'r' 'e' 'c'

A 10-bit analogue value is (high << 2) | low bits. Distance sensors sit on the analogue
channels (high bytes of sensor 0 at 58, 1 at 57, 2 at 42, 3 at 37, 4 at 36, 5 at 15, 6 at
16, 7 at 21, 8 at 63); channel +8 of motor block i is motor i's current (A = raw/61.44, the system
current's scale); channels +1..+8 of block 3 are the board's analogue inputs AIN0-7.
"""

from __future__ import annotations

import struct
import threading
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np

from gridbt.errors import BaseError
from gridbt.hw.interfaces import Clock, Pose, SensorFrame, Velocity, WallClock
from gridbt.kinematics import DEFAULT_GEOMETRY, Odometry, OmniGeometry, robot_velocity, wheel_rpm

T = TypeVar("T")

REQUEST_LEN = 47
REPLY_LEN = 101
HEAD, TAIL = b"REC", b"rec"
RPM_PER_SPEED = 27.0
MASTER_PID = 0x08
MASTER_SHUTDOWN = 0x02
BATTERY_SCALE = 36.10
CURRENT_SCALE = 61.44
VOLT_PER_RAW = 2.55 / 1024.0
BLOCKS = (14, 35, 56, 77)
BLOCK_LEN = 21

#: Absolute reply byte of each distance sensor's high bits, sensor 0..8.
DISTANCE_BYTES = (58, 57, 42, 37, 36, 15, 16, 21, 63)
#: IR sensor curve (V, m) of the Robotino's sensors; linear in between, clamped outside.
IR_CURVE = (
    (0.30, 0.41), (0.39, 0.35), (0.41, 0.30), (0.50, 0.25), (0.75, 0.18), (0.80, 0.16),
    (0.95, 0.14), (1.05, 0.12), (1.30, 0.10), (1.40, 0.09), (1.55, 0.08), (1.80, 0.07),
    (2.35, 0.05), (2.55, 0.04),
)
_CURVE_V = np.array([p[0] for p in IR_CURVE])
_CURVE_M = np.array([p[1] for p in IR_CURVE])


def voltage_to_distance(volts: float) -> float:
    """IR sensor voltage → distance in metres (the curve above, clamped to its ends)."""
    return float(np.interp(volts, _CURVE_V, _CURVE_M))


def distance_to_voltage(metres: float) -> float:
    """Distance in metres → the IR sensor's voltage (inverse of the curve, clamped)."""
    return float(np.interp(metres, _CURVE_M[::-1], _CURVE_V[::-1]))


def speed_byte(rpm: float) -> tuple[int, bool]:
    """Motor rpm → (|speed| byte in units of 27 rpm, clamped to 255; direction positive)."""
    speed = min(255, int(round(abs(rpm) / RPM_PER_SPEED)))
    return speed, speed == 0 or rpm > 0


def _analog_slot(absolute: int) -> tuple[int, int, int]:
    """(high byte, low-bits byte, bit shift) of the analogue channel at reply byte `absolute`."""
    for start in BLOCKS:
        ch = absolute - start
        if 1 <= ch <= 4:
            return absolute, start, 2 * (ch - 1)
        if 5 <= ch <= 8:
            return absolute, start + 9, 2 * (ch - 5)
    raise ValueError(f"reply byte {absolute} is not an analogue channel")


def _get10(buf: bytes, high: int, low: int, shift: int) -> int:
    return (buf[high] << 2) | ((buf[low] >> shift) & 0x3)


def _put10(buf: bytearray, high: int, low: int, shift: int, raw: int) -> None:
    raw = max(0, min(1023, int(raw)))
    buf[high] = raw >> 2
    buf[low] = (buf[low] & ~(0x3 << shift) & 0xFF) | ((raw & 0x3) << shift)


# ----- request ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Request:
    """A decoded 47-byte request: what the PC asked the board to do."""

    rpm: tuple[float, float, float]  # commanded motor speeds (speed byte × 27, signed, 0 braked)
    speed: tuple[int, int, int]
    positive: tuple[bool, bool, bool]
    brake_off: tuple[bool, bool, bool]
    reset_position: tuple[bool, bool, bool]
    digital_outputs: int
    relays: int
    power_output: int
    shutdown: bool
    pid: tuple[tuple[int, int, int], ...]

    @property
    def is_zero(self) -> bool:
        """True when no motor is asked to turn."""
        return all(r == 0 for r in self.rpm)


def encode_request(
    rpm: tuple[float, float, float],
    digital_outputs: int = 0,
    relays: int = 0,
    power_output: int = 0,
    shutdown: bool = False,
    reset_position: bool = False,
) -> bytes:
    """Motor set-points (rpm) and outputs → the 47-byte request frame."""
    buf = bytearray(REQUEST_LEN)
    buf[0:3] = HEAD
    buf[3] = MASTER_PID | (MASTER_SHUTDOWN if shutdown else 0)
    speeds = [speed_byte(r) for r in rpm]
    moving = any(s for s, _ in speeds)
    for b in range(4):
        o = 4 + 10 * b
        flags = 0
        for n in range(8):
            if n // 4 == b and digital_outputs & (1 << n):
                flags |= 1 << (1 + n % 4)
        if b < 2 and relays & (1 << b):
            flags |= 0x20
        if b < 3:
            speed, positive = speeds[b]
            flags |= 0x01 if moving else 0
            buf[o + 1] = (0x02 if positive else 0) | (0x08 if reset_position else 0)
            buf[o + 2] = speed
        else:
            buf[o + 2] = max(0, min(255, int(power_output)))
        buf[o] = flags
        buf[o + 7:o + 10] = b"\xff\xff\xff"
    buf[44:47] = TAIL
    return bytes(buf)


def decode_request(frame: bytes) -> Request:
    """A 47-byte request frame → Request; ValueError when the framing is wrong."""
    if len(frame) != REQUEST_LEN or frame[:3] != HEAD or frame[44:47] != TAIL:
        raise ValueError(f"not a {REQUEST_LEN}-byte REC…rec request")
    rpm, speed, positive, brake, reset = [], [], [], [], []
    dout = relays = 0
    for b in range(4):
        o = 4 + 10 * b
        for k in range(4):
            if frame[o] & (1 << (1 + k)):
                dout |= 1 << (4 * b + k)
        if b < 2 and frame[o] & 0x20:
            relays |= 1 << b
        if b < 3:
            s, pos, off = frame[o + 2], bool(frame[o + 1] & 0x02), bool(frame[o] & 0x01)
            speed.append(s)
            positive.append(pos)
            brake.append(off)
            reset.append(bool(frame[o + 1] & 0x08))
            rpm.append((s * RPM_PER_SPEED if pos else -s * RPM_PER_SPEED) if off else 0.0)
    pid = tuple(_three(list(frame[4 + 10 * b + 7:4 + 10 * b + 10])) for b in range(4))
    return Request(
        rpm=_three(rpm), speed=_three(speed), positive=_three(positive),
        brake_off=_three(brake), reset_position=_three(reset), digital_outputs=dout & 0xFF,
        relays=relays,
        power_output=frame[34 + 2], shutdown=bool(frame[3] & MASTER_SHUTDOWN), pid=pid,
    )


# ----- reply -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Reply:
    """A decoded 101-byte reply: raw values plus the physical quantities derived from them."""

    firmware: tuple[int, int, int] = (1, 2, 3)
    battery_raw: int = 0
    current_raw: int = 0
    digital_inputs: int = 0
    speed: tuple[int, int, int] = (0, 0, 0)  # signed, units of 27 rpm
    position: tuple[int, int, int] = (0, 0, 0)  # encoder ticks
    motor_current_raw: tuple[int, int, int] = (0, 0, 0)
    bumper: bool = False
    timer_ms: int = 0
    distance_raw: tuple[int, ...] = (0,) * 9
    analog_raw: tuple[int, ...] = (0,) * 8

    @property
    def battery_v(self) -> float:
        """Battery voltage (V = raw/36.10)."""
        return self.battery_raw / BATTERY_SCALE

    @property
    def current_a(self) -> float:
        """System current (A = raw/61.44)."""
        return self.current_raw / CURRENT_SCALE

    @property
    def motor_current_a(self) -> tuple[float, ...]:
        """Motor currents (A), same scale as the system current."""
        return tuple(r / CURRENT_SCALE for r in self.motor_current_raw)

    @property
    def rpm(self) -> tuple[float, float, float]:
        """Measured motor speeds (rpm)."""
        return tuple(s * RPM_PER_SPEED for s in self.speed)  # type: ignore[return-value]

    @property
    def distances_v(self) -> tuple[float, ...]:
        """The 9 IR sensor voltages (raw·2.55/1024)."""
        return tuple(r * VOLT_PER_RAW for r in self.distance_raw)

    @property
    def distances_m(self) -> tuple[float, ...]:
        """The 9 IR distances in metres via the sensors' curve."""
        return tuple(voltage_to_distance(v) for v in self.distances_v)

    @property
    def firmware_text(self) -> str:
        """Firmware version as 'major.minor.patch'."""
        return ".".join(str(v) for v in self.firmware)


def encode_reply(reply: Reply) -> bytes:
    """Reply → the 101-byte frame the board sends (used by the emulator and tests)."""
    buf = bytearray(REPLY_LEN)
    buf[0:3] = HEAD
    _put10(buf, 3, 4, 0, reply.current_raw)
    _put10(buf, 5, 6, 0, reply.battery_raw)
    buf[7:10] = bytes(v & 0xFF for v in reply.firmware)
    buf[10] = reply.digital_inputs & 0xFF
    for i, start in enumerate(BLOCKS):
        struct.pack_into("<I", buf, start + 17, reply.timer_ms & 0xFFFFFFFF)
        if i < 3:
            s = max(-255, min(255, int(reply.speed[i])))
            buf[start + 10] = 0x01 if s < 0 else 0
            buf[start + 11] = abs(s)
            struct.pack_into("<i", buf, start + 12, int(reply.position[i]))
            _put10(buf, *_analog_slot(start + 8), reply.motor_current_raw[i])
        else:
            for k, raw in enumerate(reply.analog_raw):
                _put10(buf, *_analog_slot(start + 1 + k), raw)
    if reply.bumper:
        buf[BLOCKS[0] + 16] |= 0x10
    for n, byte in enumerate(DISTANCE_BYTES):
        _put10(buf, *_analog_slot(byte), reply.distance_raw[n])
    buf[98:101] = TAIL
    return bytes(buf)


def _three(values: list[T]) -> tuple[T, T, T]:
    """The three values of a per-motor list as a 3-tuple."""
    a, b, c = values
    return a, b, c


def decode_reply(frame: bytes) -> Reply:
    """A 101-byte reply frame → Reply; ValueError when the framing is wrong."""
    if len(frame) != REPLY_LEN or frame[:3] != HEAD or frame[98:101] != TAIL:
        raise ValueError(f"not a {REPLY_LEN}-byte REC…rec reply")
    speed, pos, mcur = [], [], []
    for start in BLOCKS[:3]:
        s = frame[start + 11]
        speed.append(-s if frame[start + 10] & 0x01 else s)
        pos.append(struct.unpack_from("<i", frame, start + 12)[0])
        mcur.append(_get10(frame, *_analog_slot(start + 8)))
    return Reply(
        firmware=(frame[7], frame[8], frame[9]),
        battery_raw=_get10(frame, 5, 6, 0),
        current_raw=_get10(frame, 3, 4, 0),
        digital_inputs=frame[10],
        speed=_three(speed),
        position=_three(pos),
        motor_current_raw=_three(mcur),
        bumper=bool(frame[BLOCKS[0] + 16] & 0x10),
        timer_ms=struct.unpack_from("<I", frame, BLOCKS[0] + 17)[0],
        distance_raw=tuple(_get10(frame, *_analog_slot(b)) for b in DISTANCE_BYTES),
        analog_raw=tuple(_get10(frame, *_analog_slot(BLOCKS[3] + 1 + k)) for k in range(8)),
    )


# ----- framing ---------------------------------------------------------------------------
@dataclass
class FrameParser:
    """Splits a byte stream into REC…rec frames of a fixed length; resynchronises on garbage.

    A candidate that starts with REC but lacks rec at its end is dropped whole (counted in
    `bad_frames`) and the search resumes one byte later; bytes before a REC are garbage.
    """

    length: int
    bad_frames: int = 0
    garbage_bytes: int = 0
    _buf: bytearray = field(default_factory=bytearray)

    def feed(self, data: bytes) -> list[bytes]:
        """Add received bytes; return the complete, well-framed frames found so far."""
        self._buf += data
        frames: list[bytes] = []
        while True:
            i = self._buf.find(HEAD)
            if i < 0:
                keep = next((k for k in (2, 1) if self._buf.endswith(HEAD[:k])), 0)
                self.garbage_bytes += len(self._buf) - keep
                del self._buf[: len(self._buf) - keep]
                return frames
            if i:
                self.garbage_bytes += i
                del self._buf[:i]
            if len(self._buf) < self.length:
                return frames
            if self._buf[self.length - 3:self.length] == TAIL:
                frames.append(bytes(self._buf[: self.length]))
                del self._buf[: self.length]
            else:
                self.bad_frames += 1
                del self._buf[:1]

    @property
    def pending(self) -> int:
        """Bytes held back waiting for the rest of a frame."""
        return len(self._buf)


# ----- the Base adapter ------------------------------------------------------------------
class EA09Base:
    """A `Base` on the Robotino I/O board: a background thread exchanges one frame per cycle.

    `read()` returns the newest SensorFrame at once; `set_velocity` must be refreshed within
    `watchdog_ms` or the motors get zero. A port error or no valid reply for `silent_ms`
    latches a BaseError raised by the next `read()`/`set_velocity()`; from then on only zero
    set-points are sent. `stop()` and `close()` never raise.
    """

    def __init__(
        self,
        port: str,
        cycle_ms: float = 20.0,
        clock: Clock | None = None,
        *,
        baudrate: int = 115200,
        watchdog_ms: float = 250.0,
        silent_ms: float = 500.0,
        geometry: OmniGeometry = DEFAULT_GEOMETRY,
        start_pose: Pose | None = None,
        digital_outputs: int = 0,
    ) -> None:
        import serial

        self.port = port
        self.cycle_s = cycle_ms / 1000.0
        self.clock: Clock = clock or WallClock()
        self.watchdog_s = watchdog_ms / 1000.0
        self.silent_s = silent_ms / 1000.0
        self.geometry = geometry
        self.digital_outputs = digital_outputs
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._odom = Odometry(geometry)
        self._odom.reset(start_pose or Pose())
        self._set = (0.0, 0.0, 0.0)
        self._set_at = -1e9
        self._error: BaseError | None = None
        self._frame: SensorFrame | None = None
        self._first = threading.Event()
        self._parser = FrameParser(REPLY_LEN)
        self._frames_ok = 0
        self._bytes_in = 0
        self._last_ticks: tuple[int, int, int] | None = None
        self._last_timer: int | None = None
        self._closed = False
        try:
            self._serial = serial.Serial(
                port, baudrate=baudrate, bytesize=8, parity="N", stopbits=1, timeout=0.002,
                write_timeout=0.5, xonxoff=False, rtscts=False, dsrdtr=False,
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            raise BaseError(f"cannot open the I/O board port {port}: {exc}") from None
        self._serial_errors = (serial.SerialException, OSError)
        self._last_ok = self.clock.now()
        self._thread = threading.Thread(target=self._run, name=f"ea09 {port}", daemon=True)
        self._thread.start()
        if not self._first.wait(self.silent_s + 10 * self.cycle_s + 0.5) or self._frame is None:
            err = self._error
            self.close()
            raise err or BaseError(self._silent_message())

    # -- Base protocol --
    def read(self) -> SensorFrame:
        """The newest sensor frame (never blocks); raises the latched BaseError."""
        with self._lock:
            if self._error is not None:
                raise self._error
            assert self._frame is not None
            return self._frame

    def set_velocity(self, vx: float, vy: float, omega: float) -> None:
        """Command a robot velocity (mm/s, deg/s); must be refreshed within the watchdog."""
        with self._lock:
            if self._error is not None:
                raise self._error
            self._set = (float(vx), float(vy), float(omega))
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
            self._set = (0.0, 0.0, 0.0)
            self._set_at = -1e9
        self._wake.set()

    def close(self) -> None:
        """Stop the exchange thread, send a zero request, close the port (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self.stop()
        self._stop.set()
        self._wake.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        try:
            self._serial.write(encode_request((0.0, 0.0, 0.0), self.digital_outputs))
            self._serial.flush()
        except self._serial_errors:
            pass
        try:
            self._serial.close()
        except self._serial_errors:
            pass

    def __enter__(self) -> EA09Base:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- diagnostics --
    @property
    def bad_frames(self) -> int:
        """Replies dropped because their framing was wrong."""
        return self._parser.bad_frames

    @property
    def frames_ok(self) -> int:
        """Valid replies received."""
        return self._frames_ok

    # -- the exchange thread --
    def _command_rpm(self, now: float) -> tuple[float, float, float]:
        with self._lock:
            if self._error is not None or now - self._set_at > self.watchdog_s:
                return (0.0, 0.0, 0.0)
            vx, vy, w = self._set
        return wheel_rpm(vx, vy, w, self.geometry)

    def _silent_message(self) -> str:
        return (f"I/O board not responding on {self.port} for {self.silent_s * 1000:.0f} ms "
                f"(expected {REPLY_LEN}-byte REC…rec replies; got {self._frames_ok} valid, "
                f"{self._parser.bad_frames} bad frames, {self._bytes_in} bytes in all)")

    def _run(self) -> None:
        next_t = self.clock.now()
        while not self._stop.is_set():
            now = self.clock.now()
            try:
                self._serial.write(encode_request(self._command_rpm(now), self.digital_outputs))
                deadline = now + self.cycle_s
                got = False
                while not got and self.clock.now() < deadline and not self._stop.is_set():
                    data = self._serial.read(max(1, self._serial.in_waiting))
                    if data:
                        self._bytes_in += len(data)
                        frames = self._parser.feed(data)
                        for frame in frames:
                            self._accept(decode_reply(frame))
                        got = bool(frames)
            except self._serial_errors as exc:
                with self._lock:
                    if self._error is None:
                        self._error = BaseError(f"I/O board port {self.port} failed: {exc}")
                self._first.set()
                return
            if self.clock.now() - self._last_ok > self.silent_s:
                with self._lock:
                    if self._error is None:
                        self._error = BaseError(self._silent_message())
                self._first.set()
            next_t = max(next_t + self.cycle_s, self.clock.now())
            remaining = next_t - self.clock.now()
            if remaining > 0 and self._wake.wait(remaining):
                self._wake.clear()
                next_t = self.clock.now()

    def _accept(self, reply: Reply) -> None:
        now = self.clock.now()
        rpm = reply.rpm
        if (self._last_ticks is not None and self._last_timer is not None
                and reply.timer_ms > self._last_timer):
            dt_min = (reply.timer_ms - self._last_timer) / 60000.0
            d = np.subtract(reply.position, self._last_ticks) / self.geometry.ticks_per_rev
            rpm = _three([float(v) for v in d / dt_min])
        self._last_ticks, self._last_timer = reply.position, reply.timer_ms
        vx, vy, w = robot_velocity(*rpm, geom=self.geometry)
        with self._lock:
            pose = self._odom.update_ticks(reply.position)
            self._frames_ok += 1
            self._last_ok = now
            self._frame = SensorFrame(
                stamp=now, odometry=pose, velocity=Velocity(vx, vy, w), bumper=reply.bumper,
                distances_m=reply.distances_m, battery_v=reply.battery_v,
                extra={
                    "firmware": reply.firmware_text, "current_a": reply.current_a,
                    "motor_current_a": reply.motor_current_a, "motor_rpm": reply.rpm,
                    "encoders": reply.position, "timer_ms": reply.timer_ms,
                    "distances_v": reply.distances_v, "frames_ok": self._frames_ok,
                    "frames_bad": self._parser.bad_frames,
                },
            )
        self._first.set()
