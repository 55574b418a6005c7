"""The emulators on their own: the board over raw pty bytes (reply fields read at their
published offsets, not through gridbt's codec), the camera over raw HTTP."""

from __future__ import annotations

import os
import select
import struct
import time
from collections.abc import Iterator

import numpy as np
import pytest
import requests
from requests.auth import HTTPBasicAuth, HTTPDigestAuth

from gridbt.app.compose import make_simulator
from gridbt.hw.emulators import Ea09Emulator, SimBridge, VapixEmulator
from gridbt.hw.emulators.ioboard import BoardModel, BoardState
from gridbt.mission.loading import load_mission

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
LAB = os.path.join(ROOT, "missions", "lab_a_to_i.yaml")
PID = bytes([0, 0, 0, 0, 0xFF, 0xFF, 0xFF])


pytestmark = pytest.mark.usefixtures("no_leaked_threads")


class Wire:
    """The PC side of the pty, raw: write request bytes, read reply bytes."""

    def __init__(self, port: str) -> None:
        import tty

        self.fd = os.open(port, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(self.fd)

    def send(self, data: bytes) -> None:
        os.write(self.fd, data)

    def read(self, n: int, timeout: float = 0.5) -> bytes:
        out = b""
        end = time.monotonic() + timeout
        while len(out) < n and time.monotonic() < end:
            r, _, _ = select.select([self.fd], [], [], max(0.0, end - time.monotonic()))
            if r:
                out += os.read(self.fd, n - len(out))
        return out

    def close(self) -> None:
        os.close(self.fd)


@pytest.fixture
def board() -> Iterator[tuple[Ea09Emulator, Wire]]:
    with Ea09Emulator(firmware=1000, battery_v=23.5) as emu:
        wire = Wire(emu.port)
        yield emu, wire
        wire.close()


def request(speed: int, positive: bool = True) -> bytes:
    """A request with the same speed on all three motors: +0 brake off, +1 bit1 direction."""
    flags = 0x01 if speed else 0x00
    blk = bytes([flags, 0x02 if positive else 0x00, speed]) + PID
    return b"REC\x08" + blk * 3 + bytes([0, 0, 0]) + PID + b"rec"


def adc(reply: bytes, block: int, ch: int) -> int:
    """ADC channel ch of the block at `block`: high bits at +ch, low 2 bits in +8/+9."""
    return (reply[block + ch] << 2) | ((reply[block + 8 + ch // 4] >> (2 * (ch % 4))) & 3)


def velocity(reply: bytes, motor: int) -> int:
    """Signed speed of motor 0-2: +11 magnitude, +10 bit 0 set = positive."""
    block = 14 + 21 * motor
    return reply[block + 11] if reply[block + 10] & 1 else -reply[block + 11]


def position(reply: bytes, motor: int) -> int:
    """+12..+15 int32 LE of motor 0-2's slave block."""
    return struct.unpack_from("<i", reply, 14 + 21 * motor + 12)[0]


def board_time(reply: bytes) -> int:
    """Slave 0 +17..+20 uint32 LE."""
    return struct.unpack_from("<I", reply, 14 + 17)[0]


@pytest.mark.hil  # asserts on wall time
def test_board_answers_each_request_at_once(board: tuple[Ea09Emulator, Wire]) -> None:
    emu, wire = board
    t0 = time.monotonic()
    wire.send(request(0))
    reply = wire.read(101)
    assert time.monotonic() - t0 < 0.1
    assert len(reply) == 101 and reply[:3] == b"REC" and reply[98:] == b"rec"
    assert reply[14 + 10] & 0xF0 == 0x40        # firmware 1000 = code 2, bit-reversed
    # the EA09 firmware: battery high bits at byte 5, its low bits in byte 11 bits 2-3
    assert (reply[5] << 2) | ((reply[11] >> 2) & 3) == round(23.5 * 36.10)
    assert reply[7:10] == bytes([1, 4, 0])          # its version, major minor patch
    assert reply[30] & 0x0F == 0x0F and reply[51] & 0x0F == 0x0F  # open inputs read 1
    assert emu.requests[-1].is_zero and emu.raw_requests[-1] == request(0)


@pytest.mark.hil  # asserts on wall time
def test_board_integrates_encoders_and_keeps_the_set_point_without_refresh(
        board: tuple[Ea09Emulator, Wire]) -> None:
    """As the published firmware: no stop on serial silence (its 200 ms stop is
    commented out), the motors keep turning at the last set-point."""
    emu, wire = board
    wire.send(request(10))  # 270 rpm = 9000 ticks/s
    first = wire.read(101)
    time.sleep(0.1)
    wire.send(request(10))
    second = wire.read(101)
    dt = (board_time(second) - board_time(first)) / 1000.0
    assert [velocity(second, m) for m in range(3)] == [10, 10, 10]
    # turning positive, the encoder counts down
    assert position(first, 0) - position(second, 0) == pytest.approx(9000 * dt, rel=0.1, abs=30)
    time.sleep(0.5)  # no refresh: the board keeps the set-point
    wire.send(request(0))
    third = wire.read(101)
    dt = (board_time(third) - board_time(second)) / 1000.0
    assert dt > 0.45
    moved = position(second, 0) - position(third, 0)
    assert moved == pytest.approx(9000 * dt, rel=0.15)


def test_a_board_with_a_silence_stop_stops_after_it() -> None:
    """`board_stop_ms`: a board that does stop on silence (not the published firmware)."""
    with Ea09Emulator(board_stop_ms=200) as emu:
        wire = Wire(emu.port)
        try:
            wire.send(request(10))
            first = wire.read(101)
            time.sleep(0.6)
            wire.send(request(0))
            second = wire.read(101)
        finally:
            wire.close()
    moved = position(first, 0) - position(second, 0)
    assert moved == pytest.approx(9000 * 0.2, rel=0.15)


def test_board_negative_direction(board: tuple[Ea09Emulator, Wire]) -> None:
    emu, wire = board
    wire.send(request(5, positive=False))
    first = wire.read(101)
    assert [velocity(first, m) for m in range(3)] == [-5, -5, -5]
    assert emu.last_request.rpm == (-135.0, -135.0, -135.0)
    time.sleep(0.05)
    wire.send(request(5, positive=False))
    assert position(wire.read(101), 1) > position(first, 1)  # negative turning counts up


def test_board_faults(board: tuple[Ea09Emulator, Wire]) -> None:
    emu, wire = board
    emu.inject_garbage(b"\x13\x11junk")
    wire.send(request(0))
    assert wire.read(107)[:6] == b"\x13\x11junk"
    emu.drop_bytes(5)
    wire.send(request(0))
    assert len(wire.read(101, timeout=0.2)) == 96
    emu.silent = True
    wire.send(request(3))
    assert wire.read(101, timeout=0.2) == b""
    assert emu.last_request.speed == (3, 3, 3)  # still heard


def test_board_resyncs_on_request_garbage(board: tuple[Ea09Emulator, Wire]) -> None:
    emu, wire = board
    wire.send(b"RECxx" + request(0)[:20] + request(2))
    assert len(wire.read(101)) == 101
    assert emu.last_request.speed == (2, 2, 2) and emu.bad_frames == 2  # two false starts


def test_board_sensors_from_the_test(board: tuple[Ea09Emulator, Wire]) -> None:
    emu, wire = board
    emu.state.bumper = True
    emu.set_distances_v([0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3])
    wire.send(request(0))
    r = wire.read(101)
    assert r[30] & 0x10  # slave 0 +16 bit 4
    # sensors 0-8 on (slave, channel) (2,2) (2,1) (1,7) (1,2) (1,1) (0,1) (0,2) (0,7) (2,7)
    where = [(56, 2), (56, 1), (35, 7), (35, 2), (35, 1), (14, 1), (14, 2), (14, 7), (56, 7)]
    volts = [adc(r, b, c) * 2.55 / 1024 for b, c in where]
    assert volts == pytest.approx([0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3], abs=0.003)


def test_board_callbacks() -> None:
    seen = []
    with Ea09Emulator(on_wheels=lambda *r: seen.append(r),
                      sensors=lambda: {"bumper": True, "battery_v": 20.0,
                                       "positions": (5, -6, 7)}) as emu:
        wire = Wire(emu.port)
        try:
            wire.send(request(4))
            r = wire.read(101)
        finally:
            wire.close()
    assert seen[0] == (108.0, 108.0, 108.0)
    assert r[30] & 0x10 and adc(r, 3, 2) == round(20.0 * 36.10)
    assert [position(r, m) for m in range(3)] == [-5, 6, -7]  # sent with the opposite sign


# ----- camera emulator over plain requests -----
def test_camera_digest_and_basic_checks() -> None:
    with VapixEmulator(password="pw", auth="digest") as emu:
        url = emu.url + "/axis-cgi/jpg/image.cgi?resolution=160x120"
        r = requests.get(url, timeout=2)
        assert r.status_code == 401 and r.headers["WWW-Authenticate"].startswith("Digest ")
        assert requests.get(url, auth=HTTPDigestAuth("root", "bad"), timeout=2).status_code == 401
        ok = requests.get(url, auth=HTTPDigestAuth("root", "pw"), timeout=2)
        assert ok.status_code == 200 and ok.headers["Content-Type"] == "image/jpeg"
        assert requests.get(url, auth=HTTPBasicAuth("root", "pw"), timeout=2).status_code == 401
    with VapixEmulator(password="pw", auth="basic") as emu:
        url = emu.url + "/axis-cgi/bitmap/image.bmp?resolution=160x120"
        assert requests.get(url, timeout=2).headers["WWW-Authenticate"].startswith("Basic ")
        ok = requests.get(url, auth=HTTPBasicAuth("root", "pw"), timeout=2)
        assert ok.status_code == 200 and ok.content[:2] == b"BM"


def test_camera_text_endpoints() -> None:
    with VapixEmulator(auth="none") as emu:
        size = requests.get(emu.url + "/axis-cgi/imagesize.cgi?resolution=320x240&camera=1",
                            timeout=2).text
        assert "image width = 320" in size and "image height = 240" in size
        par = requests.get(emu.url + "/axis-cgi/param.cgi?action=list&group="
                           "Properties.Image.Resolution", timeout=2).text
        assert par.startswith("root.Properties.Image.Resolution=640x480,")
        bad = requests.get(emu.url + "/axis-cgi/param.cgi?action=list&group=Nope", timeout=2)
        assert bad.status_code == 200 and bad.text.startswith("# Error")
        assert requests.get(emu.url + "/axis-cgi/restart.cgi", timeout=2).status_code == 404


def test_camera_frames_from_files_cycle(tmp_path: pytest.TempPathFactory) -> None:
    import cv2

    paths = []
    for i, colour in enumerate([(255, 0, 0), (0, 255, 0)]):
        p = tmp_path / f"f{i}.png"
        cv2.imwrite(str(p), np.full((240, 320, 3), colour, np.uint8))
        paths.append(p)
    with VapixEmulator(auth="none", frames=paths) as emu:
        got = []
        for _ in range(3):
            body = requests.get(emu.url + "/axis-cgi/bitmap/image.bmp?resolution=160x120",
                                timeout=2).content
            img = cv2.imdecode(np.frombuffer(body, np.uint8), cv2.IMREAD_COLOR)
            got.append(tuple(int(v) for v in img[0, 0]))
            assert img.shape == (120, 160, 3)  # resized to the request
    assert got == [(255, 0, 0), (0, 255, 0), (255, 0, 0)]


@pytest.mark.hil  # asserts on wall time
def test_camera_latency_and_error_injection() -> None:
    with VapixEmulator(auth="none", latency_s=0.15) as emu:
        url = emu.url + "/axis-cgi/jpg/image.cgi?resolution=160x120"
        t0 = time.monotonic()
        requests.get(url, timeout=2)
        assert time.monotonic() - t0 >= 0.15
        emu.latency_s = 0.0
        emu.fail_next(503)
        assert requests.get(url, timeout=2).status_code == 503
        emu.corrupt_next()
        assert not requests.get(url, timeout=2).content.endswith(b"\xff\xd9")
        assert requests.get(url, timeout=2).content.endswith(b"\xff\xd9")


# ----- coupling -----
def test_sim_bridge_moves_the_simulated_robot() -> None:
    bridge = SimBridge(make_simulator(load_mission(LAB)))
    start = bridge.sim.true_pose()
    ticks0 = bridge.sensors()["positions"]
    from gridbt.control.kinematics import wheel_rpm

    t_end = time.monotonic() + 0.6
    while time.monotonic() < t_end:
        bridge.on_wheels(*wheel_rpm(200.0, 0.0, 0.0))
        time.sleep(0.02)
    end = bridge.sim.true_pose()
    s = bridge.sensors()
    assert end.y - start.y > 60  # drove north (the lab starts at A facing N)
    assert s["positions"][2] > ticks0[2] and s["positions"][0] < ticks0[0]
    assert len(s["distances_m"]) == 9 and s["battery_v"] > 20
    img = bridge.frame()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert 0.0 <= bridge.latency_s() < 1.0


def test_ea09_model_replies_as_the_ea09_firmware_writes() -> None:
    """BoardModel with firmware 1000 answers as robotinoserial.c: byte 4 = 0, bytes 7-9 =
    MAJOR MINOR PATCH, motor currents raw = A·156/0.15; block 3 of the request is motor 3."""
    model = BoardModel(BoardState(firmware=1000, version=(1, 2, 3)))
    blk3 = bytes([0x01, 0x00, 40]) + PID       # released, direction negative, 40
    reply = model.handle(b"REC\x08" + (bytes([0, 0x02, 0]) + PID) * 3 + blk3 + b"rec")
    assert reply[4] == 0 and reply[7:10] == bytes([1, 2, 3])
    assert reply[24] & 0xF0 == 0x40
    assert model.last_request is not None and model.last_request.power_output == -40
    # idle current 0.1 A -> raw 0.1·156/0.15 = 104 (ch0 of slave 0: high bits 26, low 0)
    assert adc(reply, 14, 0) == 104
