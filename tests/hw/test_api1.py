"""OpenRobotinoAPI 1: message bytes written by hand from the protocol description, the
stream reader, and Api1Base against the API1 emulator on 127.0.0.1."""

from __future__ import annotations

import socket
import struct
import time
from collections.abc import Iterator

import pytest

from gridbt.errors import BaseError
from gridbt.hw.drivers import api1
from gridbt.hw.drivers.api1 import Api1Base, MessageReader, ProtocolError
from gridbt.hw.emulators import Api1Emulator
from tests.conftest import wait_for

pytestmark = pytest.mark.usefixtures("no_leaked_threads")

PID = bytes([0, 0, 0, 0, 0xFF, 0xFF, 0xFF])
STOP = b"REC\x08" + (bytes([0x00, 0x02, 0]) + PID) * 3 + bytes([0, 0, 0]) + PID + b"rec"


def iocontrol(request: bytes) -> bytes:
    """An IOControl message by hand: id 0, length 76 LE, then the payload fields."""
    payload = (bytes([0, 0]) + struct.pack("<H", 8080) + bytes(5) + request + bytes([0])
               + struct.pack("<fff", 0, 0, 0) + struct.pack("<f", 1.0) + bytes(3))
    assert len(payload) == 76
    return bytes([0]) + struct.pack("<H", 76) + payload


# ----- codec -----
def test_iocontrol_bytes() -> None:
    msg = api1.encode_message(api1.IOCONTROL, api1.encode_iocontrol(STOP))
    assert msg[0:3] == b"\x00\x4c\x00"           # id 0, length 76 little-endian
    p = msg[3:]
    assert p[0] == 0 and p[1] == 0               # no image request, no shutdown
    assert p[2:4] == b"\x90\x1f"                 # UDP image port 8080
    assert p[4:9] == bytes(5)                    # NorthStar fields
    assert p[9:56] == STOP                       # the 47-byte request frame at +9
    assert p[56] == 0                            # set-odometry flag
    assert p[57:69] == bytes(12)                 # odometry x, y, phi
    assert p[69:73] == b"\x00\x00\x80\x3f"       # ceiling calibration 1.0f
    assert p[73:76] == bytes(3)
    assert msg == iocontrol(STOP)


def status_payload(frame: bytes, passive: int = 0, rate: int = 55) -> bytes:
    """An IOStatus payload by hand: u16 rate, frame at +2, NorthStar, passive at +121."""
    p = struct.pack("<H", rate) + frame + bytes(18) + bytes([passive]) + bytes(19)
    assert len(p) == 141
    return p


REPLY = b"REC" + bytes(95) + b"rec"


def test_iostatus_and_info_decode() -> None:
    s = api1.decode_iostatus(status_payload(REPLY, passive=1, rate=54))
    assert s.link_rate_hz == 54 and s.frame == REPLY and s.passive and s.frame_ok
    info = api1.decode_info(b"firmware: 670".ljust(2000, b"\0") + b"\x00")
    assert info.text == "firmware: 670" and not info.passive
    assert api1.decode_info(b"x".ljust(2000, b"\0") + b"\x01").passive
    with pytest.raises(ProtocolError):
        api1.decode_iostatus(bytes(140))


def test_reader_joins_and_splits_segments() -> None:
    info = b"\x06" + struct.pack("<H", 2001) + b"firmware: 670".ljust(2001, b"\0")
    status = b"\x01" + struct.pack("<H", 141) + status_payload(REPLY)
    stream = info + status + status
    r = MessageReader()
    got = []
    for i in range(0, len(stream), 7):  # 7-byte TCP segments
        got += r.feed(stream[i:i + 7])
    assert [m for m, _ in got] == [6, 1, 1] and r.pending == 0
    assert got[1][1] == status_payload(REPLY)
    assert MessageReader().feed(stream) == got  # and all at once


def test_reader_skips_unknown_ids_and_refuses_nonsense() -> None:
    r = MessageReader()
    assert r.feed(b"\x09\x02\x00ab" + b"\x03\x00\x00") == [(3, b"")]
    assert r.unknown == 1
    with pytest.raises(ProtocolError, match="IOStatus message of 12 bytes"):
        MessageReader().feed(b"\x01\x0c\x00")
    with pytest.raises(ProtocolError, match="announces 65535 bytes"):
        MessageReader().feed(b"\x42\xff\xff")


# ----- the emulator over a raw socket -----
class Client:
    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
        self.buf = b""

    def message(self, timeout: float = 1.0) -> tuple[int, bytes] | None:
        self.sock.settimeout(timeout)
        while True:
            if len(self.buf) >= 3:
                n = struct.unpack_from("<H", self.buf, 1)[0]
                if len(self.buf) >= 3 + n:
                    msg = (self.buf[0], self.buf[3:3 + n])
                    self.buf = self.buf[3 + n:]
                    return msg
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                return None
            if not data:
                return None
            self.buf += data

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def emu() -> Iterator[Api1Emulator]:
    with Api1Emulator() as e:
        yield e


def turn(speed: int) -> bytes:
    return b"REC\x08" + (bytes([0x01, 0x02, speed]) + PID) * 3 + bytes([0, 0, 0]) + PID + b"rec"


def test_emulator_session_info_then_status() -> None:
    with Api1Emulator(close_after_s=0.6) as emu:
        session(emu)


def session(emu: Api1Emulator) -> None:
    c = Client(emu.port)
    try:
        c.sock.sendall(iocontrol(turn(10)))
        t0 = time.monotonic()
        info = c.message()
        status = c.message()
        assert time.monotonic() - t0 < 0.5
        assert info is not None and info[0] == 6 and len(info[1]) == 2001
        assert info[1].startswith(b"firmware: 670\0") and info[1][2000] == 0
        assert status is not None and status[0] == 1 and len(status[1]) == 141
        assert status[1][2:5] == b"REC" and status[1][100:103] == b"rec" and status[1][121] == 0
        assert emu.model.last_request.rpm == (270.0, 270.0, 270.0)
        c.sock.sendall(iocontrol(turn(10)))
        assert c.message()[0] == 1  # one IOStatus per IOControl, no second Info
        # a second client is served in passive mode: its IOControl ignored
        c2 = Client(emu.port)
        try:
            c2.sock.sendall(iocontrol(STOP))
            assert c2.message()[1][2000] == 1          # Info says passive
            assert c2.message()[1][121] == 1           # and so does IOStatus
            assert emu.model.last_request.rpm == (270.0, 270.0, 270.0)
        finally:
            c2.close()
        # without IOControl the motors stop after ~0.2 s ...
        assert wait_for(lambda: emu.model.rpm == (0.0, 0.0, 0.0), 0.5)
        # ... and some time after the last one (~2 s; 0.6 s here) the robot closes
        assert c.message(timeout=1.5) is None
        assert emu.closed_idle >= 1
    finally:
        c.close()


# ----- Api1Base against the emulator -----
@pytest.mark.hil  # asserts on wall time
def test_base_reads_and_drives(emu: Api1Emulator) -> None:
    with Api1Base("127.0.0.1", emu.port, cycle_ms=30) as base:
        assert base.info is not None and base.info.text == "firmware: 670"
        f = base.read()
        assert f.extra["firmware"] == "670" and f.battery_v == pytest.approx(24.0, abs=0.03)
        base.set_velocity(0.0, 0.0, 90.0)  # 792 rpm = 29 units of 27 rpm
        assert wait_for(lambda: emu.model.last_request.speed == (29, 29, 29))
        time.sleep(0.2)
        gaps = emu.model.request_times[-6:]
        assert 0.02 < (gaps[-1] - gaps[0]) / 5 < 0.05  # IOControl every ~30 ms
        assert wait_for(lambda: base.read().extra["motor_rpm"][0] > 700)
        n = len(emu.model.requests)
    assert wait_for(lambda: len(emu.model.requests) > n)
    assert emu.model.last_request.is_zero  # close sent a zero command last


def test_second_client_gets_the_passive_mode_error(emu: Api1Emulator) -> None:
    with Api1Base("127.0.0.1", emu.port):
        with pytest.raises(BaseError, match=f"robot at 127.0.0.1:{emu.port} serves this "
                                            "client in passive mode: another client is in "
                                            "control"):
            Api1Base("127.0.0.1", emu.port)


def test_connection_busy_is_named(emu: Api1Emulator) -> None:
    emu.busy = True
    with pytest.raises(BaseError, match="answered ConnectionBusy: another client"):
        Api1Base("127.0.0.1", emu.port)


def test_nothing_listening() -> None:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with pytest.raises(BaseError, match=f"cannot connect to the robot at 127.0.0.1:{port}"):
        Api1Base("127.0.0.1", port)


@pytest.mark.hil  # asserts on wall time
@pytest.mark.parametrize("fault", ["silent", "drop", "close", "garbage"])
def test_link_faults_latch_a_named_error(emu: Api1Emulator, fault: str) -> None:
    base = Api1Base("127.0.0.1", emu.port, silent_ms=300)
    try:
        base.set_velocity(100.0, 0.0, 0.0)
        t0 = time.monotonic()
        if fault == "silent":
            emu.silent = True
        elif fault == "drop":
            emu.drop_connections()
        elif fault == "close":
            emu.close()
        else:
            emu.inject_garbage(b"\x01\xff\xff garbage")
        with pytest.raises(BaseError, match=f"robot at 127.0.0.1:{emu.port}") as info:
            while time.monotonic() - t0 < 2.0:
                base.read()
                base.set_velocity(100.0, 0.0, 0.0)
                time.sleep(0.01)
        assert time.monotonic() - t0 < 0.3 + 0.1 + 0.1  # within silent_ms + a cycle or two
        text = str(info.value)
        assert {"silent": "silent: no IOStatus for 300 ms", "drop": "connection",
                "close": "connection", "garbage": "malformed message"}[fault] in text
    finally:
        base.close()


def test_slow_answers_within_the_cycle_are_fine(emu: Api1Emulator) -> None:
    emu.latency_s = 0.01
    with Api1Base("127.0.0.1", emu.port, cycle_ms=30) as base:
        time.sleep(0.3)
        assert base.frames_ok >= 5
        base.read()


# ----- the robot's own odometry in IOStatus +122/+126/+130 -----
def test_iostatus_carries_the_robots_odometry() -> None:
    """REC's IOStatus.cpp writes odometryX/Y/Phi as f32 at message bytes 125/129/133, i.e.
    payload +122/+126/+130 (after the 3-byte header), passive mode at +121 before them."""
    p = bytearray(status_payload(REPLY))
    p[122:126] = struct.pack("<f", 1234.5)    # x mm
    p[126:130] = struct.pack("<f", -50.25)    # y mm
    p[130:134] = struct.pack("<f", 90.0)      # phi degrees
    s = api1.decode_iostatus(bytes(p))
    assert s.odometry == (1234.5, -50.25, 90.0) and not s.passive


def set_odometry(request: bytes, x_mm: float, y_mm: float, phi_deg: float) -> bytes:
    """IOControl with the set-odometry flag at +56 and f32 x, y, phi at +57/+61/+65."""
    payload = (bytes([0, 0]) + struct.pack("<H", 8080) + bytes(5) + request + bytes([1])
               + struct.pack("<fff", x_mm, y_mm, phi_deg) + struct.pack("<f", 1.0) + bytes(3))
    return bytes([0]) + struct.pack("<H", 76) + payload


def test_emulator_sets_and_integrates_its_odometry(emu: Api1Emulator) -> None:
    c = Client(emu.port)
    try:
        c.sock.sendall(set_odometry(STOP, 500.0, -20.0, 30.0))
        c.message()                                    # Info
        status = c.message()
        assert status is not None
        x, y, phi = struct.unpack_from("<3f", status[1], 122)
        assert (x, y, phi) == pytest.approx((500.0, -20.0, 30.0), abs=1e-3)
        # all three motors positive: the robot turns counter-clockwise in place
        for _ in range(10):
            c.sock.sendall(iocontrol(turn(10)))
            status = c.message()
            time.sleep(0.02)
        assert status is not None
        x2, y2, phi2 = struct.unpack_from("<3f", status[1], 122)
        assert phi2 > phi + 1.0 and (x2, y2) == pytest.approx((500.0, -20.0), abs=1.0)
    finally:
        c.sock.sendall(iocontrol(STOP))
        c.close()


def test_emulator_ignores_motion_just_after_a_bump(emu: Api1Emulator) -> None:
    """The robot-side server passes zero speed to the board for `bump_hold_s` after the
    bumper closes (REC's daemon: 1 s; 0.3 s here), then the client's set-points again."""
    emu.bump_hold_s = 0.3
    c = Client(emu.port)
    try:
        c.sock.sendall(iocontrol(turn(10)))
        c.message()
        c.message()
        assert emu.model.last_request.rpm == (270.0, 270.0, 270.0)
        emu.model.state.bumper = True
        c.sock.sendall(iocontrol(turn(10)))
        c.message()
        assert emu.model.last_request.rpm == (0.0, 0.0, 0.0) and emu.bump_holds == 1
        time.sleep(0.35)
        c.sock.sendall(iocontrol(turn(10)))
        c.message()
        assert emu.model.last_request.rpm == (270.0, 270.0, 270.0)
    finally:
        c.sock.sendall(iocontrol(STOP))
        c.close()
