"""The Robotino I/O board as a model: request bytes in, reply bytes out.

Written from the board's published frame layout, independently of gridbt's codec
(gridbt/hw/drivers/ea09.py), so that a test running the adapter against this model can find a
field the codec gets wrong. Both the serial emulator (a pty) and the OpenRobotinoAPI 1
emulator (TCP) put this model behind their transport.

Request (47 bytes): 'REC', master byte, four 10-byte blocks (motors 0-2, power output),
'rec'. Block: +0 bit0 brake off, bits1-4 digital outputs, bit5 relay; +1 bit1 direction
(1 positive), bit3 reset position; +2 |speed| (ticks per 1/900 s, rpm = 27·speed).

Reply (101 bytes): 'REC'; master block at 3 (11 bytes); slave blocks of 21 bytes at
14, 35, 56, 77; 'rec' at 98. In a block, ADC channel n has its high 8 bits at +n and its
low 2 bits in +8 (ch0-3, two bits each from bit 0) or +9 (ch4-7). Master ch0 battery
current ·61.44, ch1 battery-1 voltage ·71.02, ch2 battery voltage ·36.10. Slave +10 misc
in (bit 0 = velocity positive; slave 0 bits 4-7 = firmware code bit-reversed), +11
|velocity|, +12 int32 position with the opposite sign to the velocity, +16 digital in
(DI bits 0-3 in slaves 0 and 1, bumper bit 4 of slave 0), +17 uint32 time. Slave ch0 =
motor current ·156; slaves 0/1 ch3-6 = AIN0-7 ·1024/10; distance sensors 0-8 on
(slave, ch) = (2,2) (2,1) (1,7) (1,2) (1,1) (0,1) (0,2) (0,7) (2,7), ·1024/2.55.

An EA09 (firmware 1000) answers as its published firmware's makeMasterMessage does:
byte 4 is 0 (no battery-1 channel), bytes 7-9 its version (major, minor, patch; 1.4.0
unless told), the battery voltage's low bits in bits 2-3 of byte 11 (where REC's own
decoder does not look: at most 3 raw counts, 0.08 V); its motor currents are raw values
REC's daemon scales by 0.15 (so the raw value is the current ·156/0.15). The power output
is motor 3 to the EA09 (block 3: +0 bit 0 releases it, +1 bit 1 direction, +2 magnitude).
An EA05 master sets misc-in bit 2 (start) or 3 (stop) of a slave whose SPI transfer
failed: `BoardState.spi_error` sets them.
"""

from __future__ import annotations

import collections
import math
import struct
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

WheelsCallback = Callable[[float, float, float], None]
SensorsProvider = Callable[[], Mapping[str, Any]]

TICKS_PER_REV = 2000.0
SLAVES = (14, 35, 56, 77)
SENSOR_CHANNELS = ((2, 2), (2, 1), (1, 7), (1, 2), (1, 1), (0, 1), (0, 2), (0, 7), (2, 7))
IR_CURVE = ((0.30, 0.41), (0.39, 0.35), (0.41, 0.30), (0.50, 0.25), (0.75, 0.18),
            (0.80, 0.16), (0.95, 0.14), (1.05, 0.12), (1.30, 0.10), (1.40, 0.09),
            (1.55, 0.08), (1.80, 0.07), (2.35, 0.05), (2.55, 0.04))
#: firmware version → the code the board reports
FIRMWARE_CODE = {411: 0, 670: 1, 1000: 2}


def ir_volts(metres: float) -> float:
    """The IR sensor's voltage at this distance (the published curve, clamped)."""
    vs = [v for v, _ in IR_CURVE]
    ms = [m for _, m in IR_CURVE]
    return float(np.interp(metres, ms[::-1], vs[::-1]))


@dataclass(frozen=True)
class BoardRequest:
    """What one request asked for, as the board reads it."""

    rpm: tuple[float, float, float]
    speed: tuple[int, int, int]
    positive: tuple[bool, bool, bool]
    brake_off: tuple[bool, bool, bool]
    reset: tuple[bool, bool, bool]
    shutdown: bool
    power_output: int = 0   # motor 3 as the EA09 reads it: signed, 0 unless released

    @property
    def is_zero(self) -> bool:
        """True when no motor turns."""
        return all(r == 0 for r in self.rpm)


def read_request(frame: bytes) -> BoardRequest | None:
    """The board's reading of a 47-byte request; None when it is not one."""
    if len(frame) != 47 or frame[0:3] != b"REC" or frame[44:47] != b"rec":
        return None
    rpm: list[float] = []
    speed: list[int] = []
    positive: list[bool] = []
    brake_off: list[bool] = []
    reset: list[bool] = []
    for motor in range(3):
        block = 4 + 10 * motor
        released = bool(frame[block] & 0b1)
        forward = bool(frame[block + 1] & 0b10)
        magnitude = frame[block + 2]
        brake_off.append(released)
        positive.append(forward)
        speed.append(magnitude)
        reset.append(bool(frame[block + 1] & 0b1000))
        rpm.append(0.0 if not released else (27.0 if forward else -27.0) * magnitude)
    block3 = 4 + 10 * 3
    power = 0 if not frame[block3] & 0b1 else (
        frame[block3 + 2] if frame[block3 + 1] & 0b10 else -frame[block3 + 2])
    return BoardRequest((rpm[0], rpm[1], rpm[2]), (speed[0], speed[1], speed[2]),
                        (positive[0], positive[1], positive[2]),
                        (brake_off[0], brake_off[1], brake_off[2]), (reset[0], reset[1], reset[2]),
                        bool(frame[3] & 0b10), power)


def _adc(buf: bytearray, block: int, channel: int, value: float) -> None:
    raw = max(0, min(1023, int(round(value))))
    buf[block + channel] = raw >> 2
    low_at = block + (8 if channel < 4 else 9)
    shift = 2 * (channel % 4)
    buf[low_at] = (buf[low_at] & ~(0b11 << shift) & 0xFF) | ((raw & 0b11) << shift)


@dataclass
class BoardState:
    """Everything a reply reports, in physical units (what the emulator's owner sets)."""

    firmware: int = 670
    battery_v: float = 24.0
    current_a: float = 0.8
    bumper: bool = False
    distances_v: tuple[float, ...] = (ir_volts(0.41),) * 9
    digital_inputs: int = 0xFF           # unconnected inputs read 1
    analog_v: tuple[float, ...] = (0.0,) * 8
    encoder_sign: int = -1               # -1: a wheel turning positive counts down
    version: tuple[int, int, int] = (1, 4, 0)  # what an EA09 writes at bytes 7-9
    spi_error: Mapping[int, int] = field(default_factory=dict)  # slave → misc bits 2-3


def write_reply(state: BoardState, speed: Sequence[int], ticks: Sequence[float],
                motor_current_a: Sequence[float], time_ms: int) -> bytes:
    """The 101-byte reply for this state; `ticks` are in the velocity's sense."""
    buf = bytearray(101)
    buf[0:3] = b"REC"
    buf[98:101] = b"rec"
    master = 3
    ea09 = state.firmware == 1000
    _adc(buf, master, 0, state.current_a * 61.44)
    if ea09:
        raw = max(0, min(1023, int(round(state.battery_v * 36.10))))
        buf[master + 2] = raw >> 2
        buf[master + 8] |= (raw & 0b11) << 2
        buf[7:10] = bytes(state.version)
    else:
        _adc(buf, master, 1, state.battery_v / 2 * 71.02)
        _adc(buf, master, 2, state.battery_v * 36.10)
    amps_raw = 156.0 / 0.15 if ea09 else 156.0
    code = FIRMWARE_CODE.get(state.firmware, state.firmware if 0 <= state.firmware < 16 else 15)
    reversed_code = sum(1 << (7 - bit) for bit in range(4) if code & (1 << bit))
    for i, block in enumerate(SLAVES):
        misc = 0
        if i < 3:
            misc |= 0b1 if speed[i] > 0 else 0
            buf[block + 11] = min(255, abs(int(speed[i])))
            struct.pack_into("<i", buf, block + 12, int(round(state.encoder_sign * ticks[i])))
            _adc(buf, block, 0, motor_current_a[i] * amps_raw)
        if i == 0:
            misc |= reversed_code
        misc |= state.spi_error.get(i, 0) & 0b1100
        buf[block + 10] = misc
        struct.pack_into("<I", buf, block + 17, time_ms & 0xFFFFFFFF)
    buf[SLAVES[0] + 16] = (state.digital_inputs & 0x0F) | (0x10 if state.bumper else 0)
    buf[SLAVES[1] + 16] = (state.digital_inputs >> 4) & 0x0F
    for k in range(8):
        _adc(buf, SLAVES[k // 4], 3 + k % 4, state.analog_v[k] * 1024 / 10)
    for n, (slave, channel) in enumerate(SENSOR_CHANNELS):
        _adc(buf, SLAVES[slave], channel, state.distances_v[n] * 1024 / 2.55)
    return bytes(buf)


class BoardModel:
    """The board's behaviour: motors follow requests and stop when they are not refreshed
    within `motor_timeout_ms` (None: never, like the published EA09 firmware, whose
    silence stop is commented out; 200: the OpenRobotinoAPI 1 server); encoders
    integrate the motor speeds (or come from `sensors`); every request is recorded.
    Thread-safe.

    Coupling: `on_wheels(rpm0, rpm1, rpm2)` hears every change of the motor speeds (zero on
    the timeout); `sensors()` may supply bumper, ir_voltage (or distances_m), battery_v and
    positions (encoder ticks in the velocity's sense).
    """

    def __init__(self, state: BoardState | None = None, *,
                 on_wheels: WheelsCallback | None = None,
                 sensors: SensorsProvider | None = None,
                 motor_timeout_ms: float | None = 200.0, history: int = 100000) -> None:
        self.state = state or BoardState()
        self.on_wheels = on_wheels
        self.sensors = sensors
        self.motor_timeout_s = math.inf if motor_timeout_ms is None else motor_timeout_ms / 1000.0
        self._lock = threading.Lock()
        self._requests: collections.deque[BoardRequest] = collections.deque(maxlen=history)
        self._raw: collections.deque[bytes] = collections.deque(maxlen=history)
        self._times: collections.deque[float] = collections.deque(maxlen=history)
        self._rpm = (0.0, 0.0, 0.0)
        self._ticks = np.zeros(3)
        self._t0 = time.monotonic()
        self._last_t = self._t0
        self._last_request_t = -1e9
        self._running = False
        self.last_reply: bytes | None = None

    # -- what tests read --
    @property
    def requests(self) -> list[BoardRequest]:
        """Every request read so far (oldest first, bounded history)."""
        with self._lock:
            return list(self._requests)

    @property
    def raw_requests(self) -> list[bytes]:
        """The request frames as received."""
        with self._lock:
            return list(self._raw)

    @property
    def request_times(self) -> list[float]:
        """time.monotonic() of each recorded request."""
        with self._lock:
            return list(self._times)

    @property
    def last_request(self) -> BoardRequest | None:
        """The newest request, or None before the first."""
        with self._lock:
            return self._requests[-1] if self._requests else None

    @property
    def positions(self) -> tuple[int, int, int]:
        """Encoder ticks in the velocity's sense (what the board counts, sign aside)."""
        with self._lock:
            return tuple(int(round(p)) for p in self._ticks)  # type: ignore[return-value]

    @property
    def rpm(self) -> tuple[float, float, float]:
        """The motor speeds now (rpm)."""
        with self._lock:
            return self._rpm

    # -- behaviour --
    def _integrate(self, now: float) -> None:
        elapsed = now - self._last_t
        dt = min(elapsed, max(0.0, self._last_request_t + self.motor_timeout_s - self._last_t))
        if dt > 0:
            self._ticks += np.array(self._rpm) * TICKS_PER_REV / 60.0 * dt
        self._last_t = now

    def idle(self, now: float | None = None) -> None:
        """Call regularly: motors stop once requests are older than the timeout."""
        now = time.monotonic() if now is None else now
        stopped = False
        with self._lock:
            self._integrate(now)
            if self._running and now - self._last_request_t > self.motor_timeout_s:
                self._rpm, self._running, stopped = (0.0, 0.0, 0.0), False, True
        if stopped and self.on_wheels:
            self.on_wheels(0.0, 0.0, 0.0)

    def handle(self, frame: bytes, now: float | None = None, *, obey: bool = True) -> bytes:
        """One request frame → the reply frame; with `obey=False` (a passive client) the
        request is recorded but does not move the motors."""
        now = time.monotonic() if now is None else now
        req = read_request(frame)
        with self._lock:
            self._integrate(now)
            if req is not None:
                self._requests.append(req)
                self._raw.append(bytes(frame))
                self._times.append(now)
                if obey:
                    self._rpm, self._last_request_t = req.rpm, now
                    self._running = not req.is_zero
                    for i, reset in enumerate(req.reset):
                        if reset:
                            self._ticks[i] = 0.0
        if req is not None and obey and self.on_wheels:
            self.on_wheels(*req.rpm)
        return self.reply(now)

    def bumper_now(self) -> bool:
        """The bumper as the next reply will report it."""
        extra = self.sensors() if self.sensors else {}
        return bool(extra.get("bumper", self.state.bumper))

    def reply(self, now: float | None = None) -> bytes:
        """The reply frame for the board's state now."""
        now = time.monotonic() if now is None else now
        state = self.state
        extra = self.sensors() if self.sensors else {}
        distances = state.distances_v
        if "ir_voltage" in extra:
            distances = tuple(float(v) for v in extra["ir_voltage"])
        elif "distances_m" in extra:
            distances = tuple(ir_volts(m) for m in extra["distances_m"])
        live = replace(
            state, battery_v=float(extra.get("battery_v", state.battery_v)),
            bumper=bool(extra.get("bumper", state.bumper)), distances_v=distances)
        with self._lock:
            if "positions" in extra:
                self._ticks = np.array(extra["positions"], dtype=float)
            speed = [int(round(r / 27.0)) for r in self._rpm]
            ticks = list(self._ticks)
        currents = [0.1 + 0.02 * abs(s) for s in speed]
        out = write_reply(live, speed, ticks, currents, int((now - self._t0) * 1000.0))
        self.last_reply = out
        return out
