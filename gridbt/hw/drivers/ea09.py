"""The Robotino I/O board (EA05/EA09): the request/reply codec.

The PC is master: it sends a 47-byte request, the board answers every complete request at
once with a 101-byte reply (RS-232, 115200 8N1, no flow control). The same frames travel
inside OpenRobotinoAPI 1 messages (gridbt/hw/drivers/api1.py); the serial `Base` is in
gridbt/hw/drivers/ea09_serial.py. All multi-byte values are little-endian.

Request, 47 bytes::

    0-2    'R' 'E' 'C'
    3      master byte: bit1 shutdown, bit3 always 1 (else the EA09 ignores the PID bytes)
    4-13   block 0 (motor 0)      +0 bit0 brake off (0 forces speed 0), bits1-4 digital
    14-23  block 1 (motor 1)         outputs, bit5 relay; +1 bit1 direction (1 = positive),
    24-33  block 2 (motor 2)         bit3 reset position; +2 |speed| uint8 in encoder ticks
    34-43  block 3 (power output)    per 1/900 s (= rpm/27, clamped to 255); +3..+6 target
                                     position (0); +7..+9 KP KI KD (255 = firmware default)
    44-46  'r' 'e' 'c'

Reply, 101 bytes::

    0-2      'R' 'E' 'C'
    3-13     master block (11 bytes): ADC ch0-7 (ch0 battery current A = v/61.44, ch1
             battery-1 voltage v/71.02, ch2 battery voltage V = v/36.10, ch3-7 spare);
             on an EA09 (its firmware's makeMasterMessage) byte 4 is 0, byte 6 the power
             button, bytes 7-9 the firmware version (major, minor, patch; REC's decoder
             reads {0,0,0} as an EA05) and the battery's low bits sit in byte 11 bits 2-3
    14, 35, 56, 77   slave blocks 0-3, 21 bytes each (slaves 0-2 = motors 0-2, slave 3 =
             power output and encoder input):
        +0..+9   ADC ch0-7 (ch0 = motor or power-output current, A = v/156, and on an
                 EA09 times REC's 0.15 correction (controld2.conf motorcurrent_correction);
                 slaves 0 and 1 ch3-6 = analogue inputs AIN0-3 / AIN4-7, V = v·10/1024)
        +10      misc in: bit0 set = velocity positive; bits 2-3 SPI error flags (the
                 EA05 master sets bit 2 when a slave's start sequence, bit 3 when its
                 stop sequence, came back wrong: that block is not the slave's); slave 0
                 bits 4-7 = firmware code, bit-reversed (bit 4 = code bit 3 … bit 7 = code
                 bit 0)
        +11      |velocity| uint8, ticks per 1/900 s (rpm = 27·value)
        +12..+15 int32 encoder position, opposite sign to the velocity (a wheel turning
                 positive counts down)
        +16      digital in: bits 0-3 = DI0-3 (slave 0) or DI4-7 (slave 1); slave 0 bit 4
                 = bumper
        +17..+20 uint32 board time
    98-100   'r' 'e' 'c'

A 10-bit ADC channel n of a block has its high 8 bits at block byte +n and its low 2 bits
in +8 (channels 0-3: bits 0-1 = ch0, 2-3 = ch1, …) or +9 (channels 4-7): value =
(high << 2) | low. Firmware codes: 0 → 411, 1 → 670, 2 → 1000 (the EA09 board).
Distance sensors 0-8 (V = v·2.55/1024) sit on slave 2 ch2, slave 2 ch1, slave 1 ch7,
slave 1 ch2, slave 1 ch1, slave 0 ch1, slave 0 ch2, slave 0 ch7, slave 2 ch7.

The power output is motor 3 to the EA09 firmware (decodeMotor(data, 3)): block 3 +0 bit 0
releases it (0 forces it to 0), +1 bit 1 is its direction, +2 its magnitude; so a signed
power output -255..255 is written that way.

Choices where the layout is silent: digital output n (0-7) is bit 1+n%4 of block n//4;
relay r (0-1) is bit5 of block r; the brake is released on all three motors while any of
them has a non-zero speed (a held wheel would fight the others) and applied otherwise; a
zero speed carries direction 1.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

import numpy as np

from gridbt.errors import BaseError

REQUEST_LEN = 47
REPLY_LEN = 101
HEAD, TAIL = b"REC", b"rec"
RPM_PER_SPEED = 27.0
MASTER_PID = 0x08
MASTER_SHUTDOWN = 0x02
MASTER_BLOCK = 3
SLAVE_BLOCKS = (14, 35, 56, 77)
BATTERY_SCALE = 36.10
BATTERY1_SCALE = 71.02
CURRENT_SCALE = 61.44
MOTOR_CURRENT_SCALE = 156.0
AIN_VOLT_PER_RAW = 10.0 / 1024.0
VOLT_PER_RAW = 2.55 / 1024.0
FIRMWARE = {0: 411, 1: 670, 2: 1000}
EA09_CODE = 2
#: REC's controld2.conf: `motorcurrent_correction = 0.15` for the EA09's motor currents
EA09_CURRENT_CORRECTION = 0.15
VERSION_AT = 7             # reply bytes 7, 8, 9: the EA09 firmware's major, minor, patch
POWER_BUTTON_AT = 6
SPI_ERROR_BITS = 0x0C      # misc-in bits 2 (start sequence) and 3 (stop sequence)

#: (slave, ADC channel) of each distance sensor 0..8.
DISTANCE_CHANNELS = ((2, 2), (2, 1), (1, 7), (1, 2), (1, 1), (0, 1), (0, 2), (0, 7), (2, 7))
#: IR sensor curve (V, m); linear in between, clamped outside.
IR_CURVE = (
    (0.30, 0.41), (0.39, 0.35), (0.41, 0.30), (0.50, 0.25), (0.75, 0.18), (0.80, 0.16),
    (0.95, 0.14), (1.05, 0.12), (1.30, 0.10), (1.40, 0.09), (1.55, 0.08), (1.80, 0.07),
    (2.35, 0.05), (2.55, 0.04),
)
_CURVE_V = np.array([p[0] for p in IR_CURVE])
_CURVE_M = np.array([p[1] for p in IR_CURVE])


class ProtocolError(BaseError):
    """Bytes that are not the frames (or messages) the robot link speaks."""


def voltage_to_distance(volts: float) -> float:
    """IR sensor voltage → distance in metres (the sensor curve, clamped to its ends)."""
    return float(np.interp(volts, _CURVE_V, _CURVE_M))


def distance_to_voltage(metres: float) -> float:
    """Distance in metres → the IR sensor's voltage (inverse of the curve, clamped)."""
    return float(np.interp(metres, _CURVE_M[::-1], _CURVE_V[::-1]))


def speed_byte(rpm: float) -> tuple[int, bool]:
    """Motor rpm → (|speed| byte in units of 27 rpm, clamped to 255; direction positive);
    ValueError for a value that is not a finite number."""
    if not math.isfinite(rpm):
        raise ValueError(f"motor speed {rpm!r} is not a finite number")
    speed = min(255, int(round(abs(rpm) / RPM_PER_SPEED)))
    return speed, speed == 0 or rpm > 0


def firmware_name(code: int) -> str:
    """'670' for code 1; 'unknown (code N)' for a code the layout does not list."""
    return str(FIRMWARE[code]) if code in FIRMWARE else f"unknown (code {code})"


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
    power_output: int  # signed, as motor 3 (0 while block 3's brake-off bit is clear)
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
    """Motor set-points (rpm) and outputs → the 47-byte request frame; `power_output`
    (-255..255, clamped) goes out as motor 3, the way the EA09 firmware reads it."""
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
            level = max(-255, min(255, int(power_output)))
            flags |= 0x01 if level else 0
            buf[o + 1] = 0x02 if level >= 0 else 0
            buf[o + 2] = abs(level)
        buf[o] = flags
        buf[o + 7:o + 10] = b"\xff\xff\xff"
    buf[44:47] = TAIL
    return bytes(buf)


def decode_request(frame: bytes) -> Request:
    """A 47-byte request frame → Request; ProtocolError when the framing is wrong."""
    if len(frame) != REQUEST_LEN or frame[:3] != HEAD or frame[44:47] != TAIL:
        raise ProtocolError(f"not a {REQUEST_LEN}-byte REC…rec request")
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
    pid = tuple((frame[o + 7], frame[o + 8], frame[o + 9]) for o in (4, 14, 24, 34))
    return Request(
        rpm=(rpm[0], rpm[1], rpm[2]), speed=(speed[0], speed[1], speed[2]),
        positive=(positive[0], positive[1], positive[2]),
        brake_off=(brake[0], brake[1], brake[2]), reset_position=(reset[0], reset[1], reset[2]),
        digital_outputs=dout & 0xFF, relays=relays,
        power_output=(0 if not frame[34] & 0x01
                      else frame[36] if frame[35] & 0x02 else -frame[36]),
        shutdown=bool(frame[3] & MASTER_SHUTDOWN), pid=pid,
    )


# ----- reply -----------------------------------------------------------------------------
def adc(frame: bytes, block: int, ch: int) -> int:
    """10-bit ADC channel `ch` (0-7) of the block starting at reply byte `block`."""
    low = (frame[block + 8 + ch // 4] >> (2 * (ch % 4))) & 0x3
    return (frame[block + ch] << 2) | low


@dataclass(frozen=True)
class Reply:
    """A decoded 101-byte reply: raw values plus the physical quantities derived from them.

    `speed` is signed (positive when misc-in bit 0 is set); `position` is the encoder count
    as sent (opposite sign to the velocity); `motor_ticks` is it turned into the velocity's
    sense, which is what odometry integrates.
    """

    firmware_code: int
    master_adc: tuple[int, ...]             # 8 raw values
    slave_adc: tuple[tuple[int, ...], ...]  # 4 slaves × 8 raw values
    misc_in: tuple[int, int, int, int]
    speed: tuple[int, int, int]             # signed, units of 27 rpm
    position: tuple[int, int, int]          # encoder counts as sent
    digital_inputs: int                     # DI0-7
    bumper: bool
    time: int                               # slave 0 board time
    version: tuple[int, int, int] = (0, 0, 0)  # bytes 7-9 (an EA09's firmware version)
    power_button: bool = False              # byte 6 (EA09)

    @property
    def is_ea09(self) -> bool:
        """The board says it is an EA09 (firmware code 2 = 1000)."""
        return self.firmware_code == EA09_CODE

    @property
    def spi_errors(self) -> tuple[int, ...]:
        """The slaves (0-3) whose misc-in carries an SPI error flag (bits 2-3)."""
        return tuple(i for i, m in enumerate(self.misc_in) if m & SPI_ERROR_BITS)

    @property
    def firmware(self) -> int | None:
        """411, 670 or 1000; None for a code the layout does not list."""
        return FIRMWARE.get(self.firmware_code)

    @property
    def firmware_text(self) -> str:
        """'670', '1000 (EA09) 1.4.0' (the version from bytes 7-9) or 'unknown (code N)'."""
        name = firmware_name(self.firmware_code)
        if not self.is_ea09:
            return name
        return f"{name} (EA09)" + (" {}.{}.{}".format(*self.version) if any(self.version)
                                   else "")

    @property
    def current_correction(self) -> float:
        """REC's factor on the motor currents: 0.15 on an EA09, 1 on an EA05."""
        return EA09_CURRENT_CORRECTION if self.is_ea09 else 1.0

    @property
    def current_raw(self) -> int:
        """Master ADC ch0."""
        return self.master_adc[0]

    @property
    def battery_raw(self) -> int:
        """Master ADC ch2; on an EA09 its low 2 bits are where the EA09 firmware writes
        them, bits 2-3 of byte 11 (ch1's slot; REC's decoder looks in bits 4-5 and so
        loses up to 3 counts, 0.08 V)."""
        if self.is_ea09:
            return (self.master_adc[2] & ~0b11) | (self.master_adc[1] & 0b11)
        return self.master_adc[2]

    @property
    def current_a(self) -> float:
        """Battery current (A = raw/61.44)."""
        return self.current_raw / CURRENT_SCALE

    @property
    def battery_v(self) -> float:
        """Battery voltage (V = raw/36.10)."""
        return self.battery_raw / BATTERY_SCALE

    @property
    def battery1_v(self) -> float:
        """Battery-1 voltage (master ch1 /71.02; unused by gridbt)."""
        return self.master_adc[1] / BATTERY1_SCALE

    @property
    def rpm(self) -> tuple[float, float, float]:
        """Measured motor speeds (rpm), positive in the request's positive direction."""
        return tuple(s * RPM_PER_SPEED for s in self.speed)  # type: ignore[return-value]

    @property
    def motor_ticks(self) -> tuple[int, int, int]:
        """Encoder positions in the velocity's sense (the sent counts negated)."""
        return tuple(-p for p in self.position)  # type: ignore[return-value]

    @property
    def motor_current_a(self) -> tuple[float, float, float]:
        """Motor currents (A = slave ch0 /156, times 0.15 on an EA09 as REC's daemon)."""
        k = self.current_correction / MOTOR_CURRENT_SCALE
        return tuple(self.slave_adc[i][0] * k for i in range(3))  # type: ignore[return-value]

    @property
    def power_output_current_a(self) -> float:
        """Power-output current (A = slave 3 ch0 /156, times 0.15 on an EA09)."""
        return self.slave_adc[3][0] * self.current_correction / MOTOR_CURRENT_SCALE

    @property
    def analog_raw(self) -> tuple[int, ...]:
        """AIN0-7: slave 0 ch3-6, then slave 1 ch3-6."""
        return self.slave_adc[0][3:7] + self.slave_adc[1][3:7]

    @property
    def analog_v(self) -> tuple[float, ...]:
        """AIN0-7 in volts (raw·10/1024)."""
        return tuple(r * AIN_VOLT_PER_RAW for r in self.analog_raw)

    @property
    def distance_raw(self) -> tuple[int, ...]:
        """The 9 IR sensors' raw ADC values, sensor 0 first."""
        return tuple(self.slave_adc[s][c] for s, c in DISTANCE_CHANNELS)

    @property
    def distances_v(self) -> tuple[float, ...]:
        """The 9 IR sensor voltages (raw·2.55/1024)."""
        return tuple(r * VOLT_PER_RAW for r in self.distance_raw)

    @property
    def distances_m(self) -> tuple[float, ...]:
        """The 9 IR distances in metres via the sensor curve."""
        return tuple(voltage_to_distance(v) for v in self.distances_v)


def _firmware_code(misc: int) -> int:
    """Bits 4-7 of slave 0's misc-in carry the code bit-reversed (bit 4 = code bit 3)."""
    return sum(1 << (3 - k) for k in range(4) if misc & (1 << (4 + k)))


def decode_reply(frame: bytes) -> Reply:
    """A 101-byte reply frame → Reply; ProtocolError when the framing is wrong."""
    if len(frame) != REPLY_LEN or frame[:3] != HEAD or frame[98:101] != TAIL:
        raise ProtocolError(f"not a {REPLY_LEN}-byte REC…rec reply")
    frame = bytes(frame)
    slaves = tuple(tuple(adc(frame, s, ch) for ch in range(8)) for s in SLAVE_BLOCKS)
    misc = tuple(frame[s + 10] for s in SLAVE_BLOCKS)
    speed = tuple(frame[s + 11] if frame[s + 10] & 0x01 else -frame[s + 11]
                  for s in SLAVE_BLOCKS[:3])
    position = tuple(struct.unpack_from("<i", frame, s + 12)[0] for s in SLAVE_BLOCKS[:3])
    s0, s1 = SLAVE_BLOCKS[0], SLAVE_BLOCKS[1]
    return Reply(
        firmware_code=_firmware_code(frame[s0 + 10]),
        master_adc=tuple(adc(frame, MASTER_BLOCK, ch) for ch in range(8)),
        slave_adc=slaves,
        misc_in=misc,  # type: ignore[arg-type]
        speed=speed,  # type: ignore[arg-type]
        position=position,
        digital_inputs=(frame[s0 + 16] & 0x0F) | ((frame[s1 + 16] & 0x0F) << 4),
        bumper=bool(frame[s0 + 16] & 0x10),
        time=struct.unpack_from("<I", frame, s0 + 17)[0],
        version=(frame[VERSION_AT], frame[VERSION_AT + 1], frame[VERSION_AT + 2]),
        power_button=bool(frame[POWER_BUTTON_AT]),
    )


def describe_reply(frame: bytes) -> list[tuple[int, str, str, str]]:
    """Every field of a reply beside its offset: (offset, bytes as hex, field, value).

    What `gridbt hw check --raw` prints, so a person can hold a capture against the layout.
    """
    r = decode_reply(frame)
    rows: list[tuple[int, str, str, str]] = []

    def row(offset: int, length: int, name: str, value: str) -> None:
        rows.append((offset, frame[offset:offset + length].hex(" "), name, value))

    row(0, 3, "head", repr(bytes(frame[0:3]).decode("latin-1")))
    master_names = {0: f"battery current {r.current_a:.3f} A",
                    1: f"battery-1 voltage {r.battery1_v:.2f} V (unused)",
                    2: f"battery voltage {r.battery_v:.2f} V"}
    for ch in range(8):
        if r.is_ea09 and MASTER_BLOCK + ch == POWER_BUTTON_AT:
            row(POWER_BUTTON_AT, 1, "EA09 power button",
                "pressed" if r.power_button else "released")
            continue
        if r.is_ea09 and MASTER_BLOCK + ch == VERSION_AT:
            row(VERSION_AT, 3, "EA09 firmware version", "{}.{}.{}".format(*r.version))
        if r.is_ea09 and VERSION_AT <= MASTER_BLOCK + ch < VERSION_AT + 3:
            continue
        row(MASTER_BLOCK + ch, 1, f"master ADC ch{ch}",
            f"{r.master_adc[ch]}" + (f"  {master_names[ch]}" if ch in master_names else ""))
    row(MASTER_BLOCK + 8, 2, "master ADC low bits", "ch0-3 | ch4-7")
    row(MASTER_BLOCK + 10, 1, "master misc", str(frame[MASTER_BLOCK + 10]))
    sensors = {sc: n for n, sc in enumerate(DISTANCE_CHANNELS)}
    for i, s in enumerate(SLAVE_BLOCKS):
        who = f"motor {i}" if i < 3 else "power output"
        for ch in range(8):
            raw = r.slave_adc[i][ch]
            if ch == 0:
                amps = raw * r.current_correction / MOTOR_CURRENT_SCALE
                what = f"  {who} current {amps:.3f} A"
            elif (i, ch) in sensors:
                n = sensors[(i, ch)]
                what = (f"  distance {n}: {r.distances_v[n]:.3f} V "
                        f"= {r.distances_m[n]:.3f} m")
            elif i < 2 and 3 <= ch <= 6:
                what = f"  AIN{4 * i + ch - 3}: {raw * AIN_VOLT_PER_RAW:.3f} V"
            else:
                what = ""
            row(s + ch, 1, f"slave {i} ADC ch{ch}", f"{raw}{what}")
        row(s + 8, 2, f"slave {i} ADC low bits", "ch0-3 | ch4-7")
        misc = frame[s + 10]
        text = f"0x{misc:02x}  velocity {'positive' if misc & 1 else 'negative'}"
        if misc & SPI_ERROR_BITS:
            text += ", SPI ERROR" + (" (start)" if misc & 0x04 else "") + (
                " (stop)" if misc & 0x08 else "")
        if i == 0:
            text += f", firmware code {r.firmware_code} = {r.firmware_text}"
        row(s + 10, 1, f"slave {i} misc in", text)
        row(s + 11, 1, f"slave {i} |velocity|",
            f"{frame[s + 11]} (= {frame[s + 11] * RPM_PER_SPEED:.0f} rpm)")
        pos = struct.unpack_from("<i", frame, s + 12)[0]
        row(s + 12, 4, f"slave {i} position", f"{pos}" + (
            f" (velocity sense {-pos})" if i < 3 else ""))
        din = frame[s + 16]
        text = f"0x{din:02x}"
        if i < 2:
            text += f"  DI{4 * i}-{4 * i + 3} = " + "".join(
                str((din >> k) & 1) for k in range(4))
        if i == 0:
            text += f", bumper {'pressed' if din & 0x10 else 'open'}"
        row(s + 16, 1, f"slave {i} digital in", text)
        row(s + 17, 4, f"slave {i} time", str(struct.unpack_from("<I", frame, s + 17)[0]))
    row(98, 3, "tail", repr(bytes(frame[98:101]).decode("latin-1")))
    return rows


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
