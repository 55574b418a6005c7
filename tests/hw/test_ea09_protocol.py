"""I/O-board codec: request and reply bytes written by hand from the published layout (byte
offsets spelled out here, never produced by gridbt's encoder), and the framer."""

from __future__ import annotations

import struct

import pytest

from gridbt.hw.drivers import ea09

ZERO_PID = bytes([0, 0, 0, 0, 0xFF, 0xFF, 0xFF])  # +3..+6 target position 0, +7..+9 KP KI KD


def block(flags: int, dirbits: int, speed: int) -> bytes:
    """One 10-byte request block: +0 flags, +1 direction bits, +2 |speed|, PID defaults."""
    return bytes([flags, dirbits, speed]) + ZERO_PID


# block 3 (request bytes 34-43) is motor 3 to the EA09 firmware (decodeMotor(data, 3)):
# +0 bit 0 releases it, +1 bit 1 its direction (1 positive), +2 its magnitude
POWER_OFF = block(0x00, 0x02, 0x00)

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
    ("power output +128: block 3 (byte 34) bit 0 released, byte 35 bit 1 positive, 36 = 128",
     dict(rpm=(0.0, 0.0, 0.0), power_output=128),
     b"REC\x08" + block(0x00, 0x02, 0) * 3 + block(0x01, 0x02, 0x80) + b"rec"),
    ("power output -300 clamps to 255, direction bit clear",
     dict(rpm=(0.0, 0.0, 0.0), power_output=-300),
     b"REC\x08" + block(0x00, 0x02, 0) * 3 + block(0x01, 0x00, 0xFF) + b"rec"),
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


def blank_reply() -> bytearray:
    """101 bytes: 'REC' at 0-2, 'rec' at 98-100, everything else zero."""
    buf = bytearray(101)
    buf[0:3] = b"REC"
    buf[98:101] = b"rec"
    return buf


def idle_capture() -> bytes:
    """The published capture of an idle robot (firmware 670): battery ADC value 1020,
    unconnected digital inputs reading 1, encoder positions 820 / 1527 / -736."""
    buf = blank_reply()
    buf[5] = 1020 >> 2          # master ch2 (battery) high 8 bits at reply byte 3 + 2
    buf[11] = (1020 & 3) << 4   # its low 2 bits: master +8, bits 4-5 (= 0 here)
    buf[24] = 0x80              # slave 0 (at 14) +10 misc in: bit 7 = code bit 0 -> code 1
    buf[26:30] = struct.pack("<i", 820)    # slave 0 +12..+15 position
    buf[47:51] = struct.pack("<i", 1527)   # slave 1 (at 35) +12..+15
    buf[68:72] = struct.pack("<i", -736)   # slave 2 (at 56) +12..+15
    buf[30] = 0x0F              # slave 0 +16: DI0-3 read 1, bumper (bit 4) open
    buf[51] = 0x0F              # slave 1 +16: DI4-7 read 1
    return bytes(buf)


def test_idle_capture_decodes_to_the_published_figures() -> None:
    r = ea09.decode_reply(idle_capture())
    assert r.firmware == 670 and r.firmware_text == "670"
    assert r.battery_raw == 1020
    assert r.battery_v == pytest.approx(1020 / 36.10) and round(r.battery_v, 1) == 28.3
    assert r.digital_inputs == 0xFF
    assert r.bumper is False
    assert r.position == (820, 1527, -736)
    assert r.motor_ticks == (-820, -1527, 736)  # the velocity's sense
    assert r.speed == (0, 0, 0)


def every_field() -> bytes:
    """A reply with every field set to something distinct, offsets from the layout."""
    buf = blank_reply()
    # master block at 3: ADC ch0-7 high bits at 3..10, low bits of ch0-3 at 11, ch4-7 at 12
    buf[3] = 65 >> 2            # ch0 battery current 65 -> 65/61.44 A
    buf[4] = 869 >> 2           # ch1 battery-1 voltage 869 -> /71.02
    buf[5] = 866 >> 2           # ch2 battery voltage 866 -> /36.10
    buf[11] = (65 & 3) | (869 & 3) << 2 | (866 & 3) << 4
    buf[7] = 0x33               # ch4 (an EA05: no version there, see ea09_reply)
    buf[12] = 0b10              # ch4 low bits -> (0x33 << 2) | 2
    # slave 0 at 14 (motor 0)
    buf[14] = 312 >> 2          # ch0 motor current 312 -> 312/156 = 2.0 A
    buf[15] = 400 >> 2          # ch1 = distance sensor 5
    buf[16] = 512 >> 2          # ch2 = distance sensor 6
    buf[17] = 1023 >> 2         # ch3 = AIN0
    buf[18] = 100 >> 2          # ch4 = AIN1
    buf[21] = 700 >> 2          # ch7 = distance sensor 7
    buf[22] = (312 & 3) | (400 & 3) << 2 | (512 & 3) << 4 | (1023 & 3) << 6  # ch0-3 low
    buf[23] = (100 & 3) | (700 & 3) << 6                                  # ch4, ch7 low
    buf[24] = 0x80 | 0x01       # misc in: bit 7 = code bit 0 -> code 1 (670); bit 0 positive
    buf[25] = 10                # |velocity| 10 -> 270 rpm
    buf[26:30] = struct.pack("<i", -2000)  # turning positive, so it counted down
    buf[30] = 0x10 | 0b0101     # bumper pressed, DI0 and DI2
    buf[31:35] = struct.pack("<I", 0x12345678)  # time
    # slave 1 at 35 (motor 1)
    buf[35] = 156 >> 2          # ch0 motor current 156 -> 1.0 A
    buf[36] = 300 >> 2          # ch1 = distance sensor 4
    buf[37] = 200 >> 2          # ch2 = distance sensor 3
    buf[41] = 512 >> 2          # ch6 = AIN7
    buf[42] = 900 >> 2          # ch7 = distance sensor 2
    buf[43] = (156 & 3) | (300 & 3) << 2 | (200 & 3) << 4
    buf[44] = (512 & 3) << 4 | (900 & 3) << 6
    buf[45] = 0x00              # misc in: bit 0 clear -> velocity negative
    buf[46] = 5                 # |velocity| 5 -> -135 rpm
    buf[47:51] = struct.pack("<i", 1350)   # turning negative, so it counted up
    buf[51] = 0b1010            # DI5 and DI7
    # slave 2 at 56 (motor 2)
    buf[57] = 1000 >> 2         # ch1 = distance sensor 1
    buf[58] = 259 >> 2          # ch2 = distance sensor 0
    buf[63] = 77 >> 2           # ch7 = distance sensor 8
    buf[64] = (1000 & 3) << 2 | (259 & 3) << 4
    buf[65] = (77 & 3) << 6
    buf[66] = 0x01              # velocity positive
    buf[67] = 255
    buf[68:72] = struct.pack("<i", -7)
    # slave 3 at 77 (power output)
    buf[77] = 78 >> 2           # ch0 power-output current 78 -> 0.5 A
    buf[85] = 78 & 3
    return bytes(buf)


def test_every_field_of_a_hand_built_reply() -> None:
    r = ea09.decode_reply(every_field())
    assert r.current_raw == 65 and r.current_a == pytest.approx(65 / 61.44)
    assert r.master_adc[1] == 869 and r.battery1_v == pytest.approx(869 / 71.02)
    assert r.battery_raw == 866 and r.battery_v == pytest.approx(866 / 36.10)
    assert r.master_adc[4] == (0x33 << 2) | 2
    assert r.firmware_code == 1 and r.firmware == 670 and r.firmware_text == "670"
    assert r.speed == (10, -5, 255)            # bit 0 set = positive
    assert r.rpm == (270.0, -135.0, 255 * 27.0)
    assert r.position == (-2000, 1350, -7)
    assert r.motor_ticks == (2000, -1350, 7)   # same sign as each velocity
    assert r.motor_current_a == pytest.approx((2.0, 1.0, 0.0))   # an EA05: no correction
    assert r.power_output_current_a == pytest.approx(0.5)
    assert r.spi_errors == ()
    assert r.bumper is True
    assert r.digital_inputs == 0b1010_0101     # DI0, DI2 (slave 0), DI5, DI7 (slave 1)
    assert r.time == 0x12345678
    assert r.analog_raw == (1023, 100, 0, 0, 0, 0, 0, 512)
    assert r.analog_v == pytest.approx((1023 * 10 / 1024, 100 * 10 / 1024, 0, 0, 0, 0, 0,
                                        512 * 10 / 1024))
    assert r.distance_raw == (259, 1000, 900, 200, 300, 400, 512, 700, 77)
    assert r.distances_v == pytest.approx(tuple(v * 2.55 / 1024 for v in r.distance_raw))
    v0 = 259 * 2.55 / 1024     # 0.6449 V lies between (0.50, 0.25) and (0.75, 0.18)
    assert r.distances_m[0] == pytest.approx(0.25 + (v0 - 0.50) / 0.25 * (0.18 - 0.25))
    assert r.distances_m[8] == pytest.approx(0.41)  # 0.19 V: beyond the far end


@pytest.mark.parametrize("misc,code,firmware", [
    (0x00, 0, "411"), (0x80, 1, "670"), (0x40, 2, "1000 (EA09) 1.2.5"),
    (0xC0, 3, "unknown (code 3)"),
    (0x10, 8, "unknown (code 8)"), (0xF0 | 0x01, 15, "unknown (code 15)"),
])
def test_firmware_code_is_bit_reversed(misc: int, code: int, firmware: str) -> None:
    buf = bytearray(idle_capture())
    buf[24] = misc
    buf[7:10] = bytes([1, 2, 5])  # bytes 7-9 are a version only on an EA09 (code 2)
    r = ea09.decode_reply(bytes(buf))
    assert r.firmware_code == code and r.firmware_text == firmware


def test_bumper_is_bit4_of_slave0_only() -> None:
    buf = bytearray(idle_capture())
    buf[30] = 0xEF
    buf[51] = 0x10          # bit 4 of slave 1 is not the bumper
    assert ea09.decode_reply(bytes(buf)).bumper is False


def test_describe_reply_lists_every_field_at_its_offset() -> None:
    rows = {(off, name): value for off, _, name, value in ea09.describe_reply(every_field())}
    assert "battery voltage 23.99 V" in rows[(5, "master ADC ch2")]
    assert "firmware code 1 = 670" in rows[(24, "slave 0 misc in")]
    assert "velocity positive" in rows[(24, "slave 0 misc in")]
    assert rows[(26, "slave 0 position")] == "-2000 (velocity sense 2000)"
    assert "bumper pressed" in rows[(30, "slave 0 digital in")]
    assert "distance 0" in rows[(58, "slave 2 ADC ch2")]
    assert rows[(31, "slave 0 time")] == str(0x12345678)
    offsets = sorted(off for off, _ in rows)
    assert offsets[0] == 0 and offsets[-1] == 98


@pytest.mark.parametrize("volts,metres", [
    (0.0, 0.41), (0.30, 0.41), (0.345, 0.38), (0.75, 0.18), (2.55, 0.04), (3.0, 0.04),
])
def test_ir_curve(volts: float, metres: float) -> None:
    assert ea09.voltage_to_distance(volts) == pytest.approx(metres)


def test_curve_inverse() -> None:
    for m in (0.05, 0.1, 0.2, 0.3, 0.4):
        assert ea09.voltage_to_distance(ea09.distance_to_voltage(m)) == pytest.approx(m)


def test_bad_lengths_are_refused() -> None:
    with pytest.raises(ea09.ProtocolError):
        ea09.decode_reply(b"REC" + bytes(94) + b"rec")
    with pytest.raises(ea09.ProtocolError):
        ea09.decode_request(b"REC" + bytes(41) + b"xyz")


# ----- framing -----
FRAME = idle_capture()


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


def ea09_reply(version: tuple[int, int, int] = (1, 4, 0)) -> bytes:
    """An idle reply as the EA09 firmware 1.4.0 writes it (robotinoserial.c,
    makeMasterMessage / encodeMotor): master block at 3 = current, 0, battery, 0, MAJOR,
    MINOR, PATCH, 0, low bits, 0, 0; slave 0 misc in (byte 24) bit 6 = code bit 1."""
    buf = blank_reply()
    buf[5] = 866 >> 2                 # battery high bits (byte 3 + 2)
    buf[11] = (866 & 3) << 2          # its low bits: byte 11 bits 2-3, as the EA09 writes
    buf[7:10] = bytes(version)        # bytes 7, 8, 9: major, minor, patch
    buf[24] = 0x40                    # code 2 = firmware 1000 (EA09)
    buf[14] = 100 >> 2                # slave 0 ch0: motor 0 current raw 100
    buf[22] = 100 & 3
    return bytes(buf)


def test_ea09_version_at_bytes_7_to_9() -> None:
    r = ea09.decode_reply(ea09_reply())
    assert r.is_ea09 and r.version == (1, 4, 0)
    assert r.firmware_text == "1000 (EA09) 1.4.0"
    assert r.battery_raw == 866 and r.battery_v == pytest.approx(866 / 36.10)
    # REC's controld2 multiplies an EA09's motor currents by 0.15 (motorcurrent_correction)
    assert r.motor_current_a[0] == pytest.approx(100 / 156 * 0.15)
    rows = {(off, name): (hexed, value) for off, hexed, name, value
            in ea09.describe_reply(ea09_reply())}
    assert rows[(7, "EA09 firmware version")] == ("01 04 00", "1.4.0")
    assert "motor 0 current 0.096 A" in rows[(14, "slave 0 ADC ch0")][1]
    # an EA05 (code 1) has no version there: bytes 7-9 stay master ADC channels
    buf = bytearray(ea09_reply())
    buf[24] = 0x80
    r5 = ea09.decode_reply(bytes(buf))
    assert r5.firmware_text == "670" and r5.motor_current_a[0] == pytest.approx(100 / 156)
    assert (7, "master ADC ch4") in {(o, n) for o, _, n, _ in ea09.describe_reply(bytes(buf))}


@pytest.mark.parametrize("slave,misc,flags", [(0, 0x80 | 0x04, "(start)"),
                                               (2, 0x08, "(stop)"), (3, 0x0C, "(start) (stop)")])
def test_spi_error_bits_are_misc_in_bits_2_and_3(slave: int, misc: int, flags: str) -> None:
    """The EA05 master (qDSA master/main.c) ORs SPIERROR0 (bit 2) into a slave's misc in
    (block +10: bytes 24, 45, 66, 87) when its start sequence, SPIERROR1 (bit 3) when its
    stop sequence, came back wrong."""
    buf = bytearray(idle_capture())
    at = (14, 35, 56, 77)[slave] + 10
    buf[at] |= misc
    r = ea09.decode_reply(bytes(buf))
    assert r.spi_errors == (slave,)
    rows = {(o, n): v for o, _, n, v in ea09.describe_reply(bytes(buf))}
    assert f"SPI ERROR {flags}" in rows[(at, f"slave {slave} misc in")]
    assert ea09.decode_reply(idle_capture()).spi_errors == ()


def test_request_power_output_decodes_as_motor_3() -> None:
    # block 3 = request bytes 34-43: +0 bit 0 released, +1 bit 1 direction, +2 magnitude
    frame = bytearray(b"REC\x08" + block(0x00, 0x02, 0) * 3 + block(0x01, 0x00, 77) + b"rec")
    assert ea09.decode_request(bytes(frame)).power_output == -77
    frame[34] = 0x00                  # brake-off bit clear: the firmware forces 0
    assert ea09.decode_request(bytes(frame)).power_output == 0
