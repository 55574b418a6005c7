"""EA09 codec: request/reply bytes written by hand from the published EA09 layout, and
the framer."""

from __future__ import annotations

import pytest

from gridbt.hw import ea09

ZERO_PID = bytes([0, 0, 0, 0, 0xFF, 0xFF, 0xFF])  # +3..+6 target position 0, +7..+9 KP KI KD


def block(flags: int, dirbits: int, speed: int) -> bytes:
    """One 10-byte request block, written straight from the published EA09 layout."""
    return bytes([flags, dirbits, speed]) + ZERO_PID


POWER_OFF = block(0x00, 0x00, 0x00)

# (description, kwargs for encode_request, expected 47 bytes)
REQUEST_CASES = [
    ("all stopped: brakes on, direction bit 1, speed 0",
     dict(rpm=(0.0, 0.0, 0.0)),
     b"REC\x08" + block(0x00, 0x02, 0) * 3 + POWER_OFF + b"rec"),
    ("turn in place, 792 rpm each = 29 units of 27 rpm, brakes off",
     dict(rpm=(792.0, 792.0, 792.0)),
     b"REC\x08" + block(0x01, 0x02, 0x1D) * 3 + POWER_OFF + b"rec"),
    ("negative direction clears bit1; 7000 rpm clamps to 255; a 0-rpm motor is released too",
     dict(rpm=(-100.0, 0.0, 7000.0)),
     b"REC\x08" + block(0x01, 0x00, 4) + block(0x01, 0x02, 0) + block(0x01, 0x02, 0xFF)
     + POWER_OFF + b"rec"),
    ("13 rpm rounds to speed 0: not moving, brakes stay on",
     dict(rpm=(13.0, -13.0, 0.0)),
     b"REC\x08" + block(0x00, 0x02, 0) * 3 + POWER_OFF + b"rec"),
    ("14 rpm rounds to speed 1",
     dict(rpm=(14.0, 0.0, 0.0)),
     b"REC\x08" + block(0x01, 0x02, 1) + block(0x01, 0x02, 0) * 2 + POWER_OFF + b"rec"),
    ("digital outputs 0,2 in block 0 bits 1,3; 5,7 in block 1 bits 2,4; relay 1 = block 1 bit5",
     dict(rpm=(0.0, 0.0, 0.0), digital_outputs=0b1010_0101, relays=0b10),
     b"REC\x08" + block(0x0A, 0x02, 0) + block(0x34, 0x02, 0) + block(0x00, 0x02, 0)
     + POWER_OFF + b"rec"),
    ("shutdown sets master bit1 beside bit3; reset position is bit3 of +1",
     dict(rpm=(0.0, 0.0, 0.0), shutdown=True, reset_position=True),
     b"REC\x0a" + block(0x00, 0x0A, 0) * 3 + POWER_OFF + b"rec"),
    ("power output PWM in block 3 +2",
     dict(rpm=(0.0, 0.0, 0.0), power_output=128),
     b"REC\x08" + block(0x00, 0x02, 0) * 3 + block(0x00, 0x00, 0x80) + b"rec"),
]


@pytest.mark.parametrize("desc,kwargs,expected", REQUEST_CASES,
                         ids=[c[0][:40] for c in REQUEST_CASES])
def test_request_bytes(desc: str, kwargs: dict, expected: bytes) -> None:
    assert len(expected) == 47
    assert ea09.encode_request(**kwargs) == expected


def test_decode_request_reads_hand_written_bytes() -> None:
    raw = b"REC\x08" + block(0x01, 0x00, 4) + block(0x01, 0x02, 0) + block(0x01, 0x02, 0xFF) \
        + POWER_OFF + b"rec"
    req = ea09.decode_request(raw)
    assert req.rpm == (-108.0, 0.0, 255 * 27.0)
    assert req.brake_off == (True, True, True)
    assert not req.shutdown and not req.is_zero
    braked = ea09.decode_request(b"REC\x08" + block(0x00, 0x02, 9) * 3 + POWER_OFF + b"rec")
    assert braked.is_zero  # brake on forces speed 0 whatever the speed byte says


def hand_reply() -> bytearray:
    """A 101-byte reply laid out by hand from the published EA09 layout and the module's
    documented choices."""
    buf = bytearray(101)
    buf[0:3], buf[98:101] = b"REC", b"rec"
    buf[3], buf[4] = 0x10, 0x01  # system current raw (0x10 << 2) | 1 = 65
    buf[5], buf[6] = 0xD8, 0x02  # battery raw (0xD8 << 2) | 2 = 866
    buf[7:10] = bytes([1, 2, 3])  # firmware 1.2.3
    buf[24], buf[25] = 0x01, 10  # motor 0: sign bit set, |speed| 10 -> -270 rpm
    buf[26:30] = (-2000).to_bytes(4, "little", signed=True)  # motor 0 encoder
    buf[45], buf[46] = 0x00, 5  # motor 1 (block at 35): +10, +11
    buf[47:51] = (4096).to_bytes(4, "little", signed=True)
    buf[30] = 0x10  # bumper: byte 30 bit4
    buf[31:35] = bytes([0x78, 0x56, 0x34, 0x12])  # timer 0x12345678 ms
    buf[58], buf[56] = 0x40, 0b0000_1100  # sensor 0: high at 58, low bits 2-3 of block 2 +0
    buf[21], buf[23] = 0xFF, 0b0011_0000  # sensor 7: high at 21, low bits 4-5 of block 0 +9
    buf[36], buf[35] = 0x80, 0b0000_0001  # sensor 4: high at 36 (block 1 +1), low bits 0-1
    return buf


def test_reply_fields_from_hand_written_bytes() -> None:
    r = ea09.decode_reply(bytes(hand_reply()))
    assert r.battery_raw == 866 and r.battery_v == pytest.approx(866 / 36.10)
    assert r.current_raw == 65 and r.current_a == pytest.approx(65 / 61.44)
    assert r.firmware_text == "1.2.3"
    assert r.speed == (-10, 5, 0) and r.rpm == (-270.0, 135.0, 0.0)
    assert r.position == (-2000, 4096, 0)
    assert r.bumper is True
    assert r.timer_ms == 0x12345678
    assert r.distance_raw[0] == 259
    assert r.distance_raw[7] == 1023
    assert r.distance_raw[4] == 513
    assert r.distances_v[0] == pytest.approx(259 * 2.55 / 1024)
    # 0.6449 V lies between (0.50, 0.25) and (0.75, 0.18)
    v0 = 259 * 2.55 / 1024
    assert r.distances_m[0] == pytest.approx(0.25 + (v0 - 0.50) / 0.25 * (0.18 - 0.25))
    v7 = 1023 * 2.55 / 1024
    assert r.distances_m[7] == pytest.approx(0.05 + (v7 - 2.35) / 0.20 * (0.04 - 0.05))
    assert r.distances_m[1] == pytest.approx(0.41)  # 0 V clamps to the far end of the curve


def test_bumper_is_bit4_only() -> None:
    buf = hand_reply()
    buf[30] = 0xEF
    assert ea09.decode_reply(bytes(buf)).bumper is False


def test_encoder_writes_the_same_bytes_as_the_hand_layout() -> None:
    reply = ea09.Reply(firmware=(1, 2, 3), battery_raw=866, current_raw=65, speed=(-10, 5, 0),
                       position=(-2000, 4096, 0), bumper=True, timer_ms=0x12345678,
                       distance_raw=(259, 0, 0, 0, 513, 0, 0, 1023, 0))
    out = bytearray(ea09.encode_reply(reply))
    expected = hand_reply()
    for start in (35, 56, 77):  # the encoder repeats the timer in every block
        expected[start + 17:start + 21] = bytes([0x78, 0x56, 0x34, 0x12])
    assert out == expected


@pytest.mark.parametrize("volts,metres", [
    (0.0, 0.41), (0.30, 0.41), (0.345, 0.38), (0.75, 0.18), (2.55, 0.04), (3.0, 0.04),
])
def test_ir_curve(volts: float, metres: float) -> None:
    assert ea09.voltage_to_distance(volts) == pytest.approx(metres)


def test_curve_inverse() -> None:
    for m in (0.05, 0.1, 0.2, 0.3, 0.4):
        assert ea09.voltage_to_distance(ea09.distance_to_voltage(m)) == pytest.approx(m)


def test_bad_lengths_are_refused() -> None:
    with pytest.raises(ValueError):
        ea09.decode_reply(b"REC" + bytes(94) + b"rec")
    with pytest.raises(ValueError):
        ea09.decode_request(b"REC" + bytes(41) + b"xyz")


# ----- framing -----
FRAME = ea09.encode_reply(ea09.Reply(battery_raw=866))


def test_two_frames_back_to_back() -> None:
    p = ea09.FrameParser(101)
    assert p.feed(FRAME + FRAME) == [FRAME, FRAME]
    assert p.bad_frames == 0 and p.garbage_bytes == 0


def test_garbage_before_a_frame_is_skipped() -> None:
    p = ea09.FrameParser(101)
    assert p.feed(b"\x00\xffjunkRE" + FRAME) == [FRAME]
    assert p.garbage_bytes == 8 and p.bad_frames == 0


def test_partial_frame_then_full_frame_drops_the_partial() -> None:
    p = ea09.FrameParser(101)
    assert p.feed(FRAME[:60]) == []
    assert p.feed(FRAME) == [FRAME]
    assert p.bad_frames == 1


def test_frame_split_byte_by_byte() -> None:
    p = ea09.FrameParser(101)
    out = []
    for i in range(len(FRAME)):
        out += p.feed(FRAME[i:i + 1])
    assert out == [FRAME] and p.pending == 0


def test_wrong_tail_is_dropped_never_half_parsed() -> None:
    p = ea09.FrameParser(101)
    broken = FRAME[:98] + b"xyz"
    assert p.feed(broken) == []
    assert p.bad_frames == 1
    assert p.feed(FRAME) == [FRAME]


def test_dropped_bytes_inside_a_frame() -> None:
    p = ea09.FrameParser(101)
    short = FRAME[:40] + FRAME[50:]
    assert p.feed(short + FRAME + FRAME) == [FRAME, FRAME]
    assert p.bad_frames == 1
