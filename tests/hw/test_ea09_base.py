"""EA09Base against the board emulator (written from the published layout) on a real pty."""

from __future__ import annotations

import math
import os
import signal
import threading
import time
from collections.abc import Iterator

import pytest

from gridbt.errors import BaseError
from gridbt.hw.drivers.ea09_serial import EA09Base
from gridbt.hw.emulators import Ea09Emulator
from gridbt.hw.interfaces import Pose
from tests.conftest import wait_for

ZERO_PID = bytes([0, 0, 0, 0, 0xFF, 0xFF, 0xFF])


@pytest.fixture
def emu() -> Iterator[Ea09Emulator]:
    threads = set(threading.enumerate())
    with Ea09Emulator(battery_v=24.0) as e:
        yield e
    assert wait_for(lambda: set(threading.enumerate()) <= threads, 2.0), "threads leaked"


@pytest.fixture
def base(emu: Ea09Emulator) -> Iterator[EA09Base]:
    b = EA09Base(emu.port, cycle_ms=20)
    yield b
    b.close()


def test_first_reading(base: EA09Base) -> None:
    f = base.read()
    assert f.extra["firmware"] == "670"
    assert f.battery_v == pytest.approx(24.0, abs=1 / 36.1)
    assert f.bumper is False
    assert len(f.distances_m) == 9


@pytest.mark.hil  # asserts on wall time
def test_exchange_runs_at_the_cycle(base: EA09Base, emu: Ea09Emulator) -> None:
    time.sleep(0.5)
    times = emu.request_times
    gaps = [b - a for a, b in zip(times[-15:], times[-14:])]
    assert 0.015 < sum(gaps) / len(gaps) < 0.04
    assert base.bad_frames == 0


def test_bumper_battery_and_distances_decode(base: EA09Base, emu: Ea09Emulator) -> None:
    emu.state.bumper = True
    emu.state.battery_v = 21.5
    dist = [0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.41]
    emu.set_distances_m(dist)
    assert wait_for(lambda: base.read().bumper)
    f = base.read()
    assert f.battery_v == pytest.approx(21.5, abs=1 / 36.1)
    assert f.distances_m == pytest.approx(dist, abs=0.005)
    emu.state.bumper = False
    assert wait_for(lambda: not base.read().bumper)


def test_turn_request_bytes_on_the_wire(base: EA09Base, emu: Ea09Emulator) -> None:
    # 90 deg/s in place: m = rb·ω·k = 0.132·(π/2)·3819.7 ≈ 792 rpm -> 29 units of 27 rpm
    base.set_velocity(0.0, 0.0, 90.0)
    turn = b"REC\x08" + (bytes([0x01, 0x02, 29]) + ZERO_PID) * 3 \
        + bytes([0, 0x02, 0]) + ZERO_PID + b"rec"
    assert wait_for(lambda: emu.raw_requests[-1] == turn)
    base.stop()
    stop = b"REC\x08" + (bytes([0x00, 0x02, 0]) + ZERO_PID) * 3 \
        + bytes([0, 0x02, 0]) + ZERO_PID + b"rec"
    assert wait_for(lambda: emu.raw_requests[-1] == stop, 0.1)


def test_digital_outputs_on_the_wire(base: EA09Base, emu: Ea09Emulator) -> None:
    # block +0 bits 1-4 carry digital outputs: DO0-3 in motor 0's block (request byte 4),
    # DO4-7 in motor 1's (byte 14); output 5 is bit 2 of byte 14
    base.set_output(5, True)
    on = b"REC\x08" + bytes([0x00, 0x02, 0]) + ZERO_PID + bytes([0x04, 0x02, 0]) + ZERO_PID \
        + bytes([0x00, 0x02, 0]) + ZERO_PID + bytes([0, 0x02, 0]) + ZERO_PID + b"rec"
    assert wait_for(lambda: emu.raw_requests[-1] == on)
    base.set_output(5, False)
    assert wait_for(lambda: emu.raw_requests[-1][14] == 0x00)
    with pytest.raises(ValueError):
        base.set_output(8, True)


def test_encoders_become_odometry(emu: Ea09Emulator) -> None:
    with EA09Base(emu.port, start_pose=Pose(1000.0, 0.0, 90.0)) as base:
        start = emu.positions
        t_end = time.monotonic() + 0.6
        while time.monotonic() < t_end:
            base.set_velocity(150.0, 0.0, 0.0)  # forward = north
            time.sleep(0.02)
        base.stop()
        time.sleep(0.15)
        ticks = emu.positions
        f = base.read()
    # forward motion turns motor 2 positive and motor 0 negative, motor 1 not at all;
    # the rim of wheel 2 moves (√3/2)·d, one tick is 2π·40 mm / (2000·16). The board counts
    # a positive wheel down: odometry must still move forwards.
    d2 = ticks[2] - start[2]
    assert ticks[1] == start[1] and ticks[0] - start[0] == pytest.approx(-d2, abs=1)
    distance = d2 * (2 * math.pi * 40.0) / (2000 * 16) / (math.sqrt(3) / 2)
    assert distance > 60
    assert f.odometry.y == pytest.approx(distance, abs=1.0)
    assert f.odometry.x == pytest.approx(1000.0, abs=0.5)
    assert f.odometry.phi_deg == pytest.approx(90.0, abs=0.1)


def test_measured_velocity_has_the_commanded_sign(base: EA09Base, emu: Ea09Emulator) -> None:
    for _ in range(15):
        base.set_velocity(150.0, 0.0, 0.0)
        time.sleep(0.02)
    f = base.read()
    assert f.velocity.vx == pytest.approx(150.0, abs=15.0)
    assert f.extra["motor_rpm"][2] > 0 > f.extra["motor_rpm"][0]
    base.stop()


def test_a_board_counting_the_other_way_turns_odometry_backwards() -> None:
    """The sign matters: with encoders counting like the velocity, odometry runs backwards
    (what `hw check --wheels` is there to catch)."""
    with Ea09Emulator(encoder_sign=+1) as emu, EA09Base(emu.port,
                                                        start_pose=Pose(0.0, 0.0, 90.0)) as b:
        t_end = time.monotonic() + 0.4
        while time.monotonic() < t_end:
            b.set_velocity(150.0, 0.0, 0.0)
            time.sleep(0.02)
        b.stop()
        time.sleep(0.1)
        assert b.read().odometry.y < -20


def test_watchdog_zeroes_an_unrefreshed_set_point(base: EA09Base, emu: Ea09Emulator) -> None:
    base.set_velocity(100.0, 0.0, 0.0)
    t_set = time.monotonic()
    assert wait_for(lambda: not emu.last_request.is_zero)
    assert wait_for(lambda: emu.last_request.is_zero, 1.0)
    times, reqs = emu.request_times, emu.requests
    first_zero = next(t for t, r in zip(times, reqs) if t > t_set + 0.05 and r.is_zero)
    assert 0.2 < first_zero - t_set < 0.45


def test_refreshed_set_point_keeps_moving(base: EA09Base, emu: Ea09Emulator) -> None:
    for _ in range(30):
        base.set_velocity(100.0, 0.0, 0.0)
        time.sleep(0.02)
    assert not emu.last_request.is_zero


def test_close_sends_zero(emu: Ea09Emulator) -> None:
    base = EA09Base(emu.port)
    base.set_velocity(0.0, 200.0, 0.0)
    assert wait_for(lambda: not emu.last_request.is_zero)
    n = len(emu.requests)
    base.close()
    assert wait_for(lambda: len(emu.requests) > n)
    time.sleep(0.05)
    assert emu.last_request.is_zero
    base.close()  # idempotent


def test_resync_after_garbage_and_dropped_bytes(base: EA09Base, emu: Ea09Emulator) -> None:
    ok0 = base.frames_ok
    emu.inject_garbage(b"\x00RECjunk\xffREC" + bytes(30))
    emu.drop_bytes(7, replies=3)
    batteries = set()
    t_end = time.monotonic() + 0.4
    while time.monotonic() < t_end:
        batteries.add(round(base.read().battery_v, 3))
        time.sleep(0.003)
    assert base.bad_frames >= 3  # each shortened reply is dropped whole
    assert base.frames_ok > ok0 + 5
    assert len(batteries) == 1  # never a half-parsed value
    base.read()  # still healthy


@pytest.mark.hil  # asserts on wall time
def test_silent_board_raises_on_read_and_set_velocity(base: EA09Base, emu: Ea09Emulator) -> None:
    base.set_velocity(100.0, 0.0, 0.0)
    assert wait_for(lambda: not emu.last_request.is_zero)
    emu.silent = True
    t0 = time.monotonic()
    with pytest.raises(BaseError) as info:
        while time.monotonic() - t0 < 2.0:
            base.set_velocity(100.0, 0.0, 0.0)
            base.read()
            time.sleep(0.01)
    assert 0.45 < time.monotonic() - t0 < 1.0
    assert f"I/O board not responding on {emu.port} for 500 ms" in str(info.value)
    with pytest.raises(BaseError, match="not responding"):
        base.read()
    base.stop()  # never raises on the safe-stop path
    time.sleep(0.1)
    assert emu.last_request.is_zero  # after the error only zero set-points go out


@pytest.mark.hil  # asserts on wall time
def test_opening_a_silent_board_fails_fast(emu: Ea09Emulator) -> None:
    emu.silent = True
    t0 = time.monotonic()
    with pytest.raises(BaseError, match=f"not responding on {emu.port} for 300 ms"):
        EA09Base(emu.port, silent_ms=300)
    assert time.monotonic() - t0 < 1.5


def test_missing_port() -> None:
    with pytest.raises(BaseError, match="cannot open the I/O board port /dev/nonexistent-gridbt"):
        EA09Base("/dev/nonexistent-gridbt")


def test_port_vanishing_is_reported(emu: Ea09Emulator) -> None:
    base = EA09Base(emu.port)
    try:
        os.kill(base.keeper_pid, signal.SIGKILL)  # the port's holder dies: exchanges fail
        assert wait_for(lambda: base._error is not None)
        with pytest.raises(BaseError, match=emu.port):
            base.read()
    finally:
        base.close()


# ----- the link keeper (the board has no stop on silence: the keeper is the stop) -----
def moving_request() -> bytes:
    """47 bytes by hand: 'REC', master 0x08, blocks at 4/14/24 with +0 0x01 brake off, +1
    0x02 positive, +2 speed 10, +7..+9 PID 255; block 3 at 34; 'rec' at 44."""
    frame = bytearray(47)
    frame[0:3], frame[3], frame[44:47] = b"REC", 0x08, b"rec"
    for o in (4, 14, 24):
        frame[o], frame[o + 1], frame[o + 2] = 0x01, 0x02, 10
        frame[o + 7:o + 10] = b"\xff\xff\xff"
    return bytes(frame)


def test_the_keeper_repeats_then_zeroes_after_hold_and_exits(emu: Ea09Emulator) -> None:
    from gridbt.hw.drivers.ea09_serial import _start_keeper

    proc = _start_keeper(emu.port, 115200, 20.0, 300.0, 15.0)
    try:
        assert proc.stdin is not None
        t0 = time.monotonic()
        os.write(proc.stdin.fileno(), moving_request())
        assert proc.wait(timeout=3.0) == 0
        reqs = list(zip(emu.request_times, emu.requests))
        moving = [t for t, r in reqs if not r.is_zero]
        zeros = [t for t, r in reqs if r.is_zero]
        assert len(moving) >= 10        # repeated every 20 ms while the set-point was fresh
        assert len(zeros) == 1 and zeros[0] > moving[-1]
        assert 0.28 < zeros[0] - t0 < 0.45   # hold_ms 300 and a cycle
        assert emu.model.rpm == (0.0, 0.0, 0.0)
    finally:
        proc.kill()
        proc.wait()
        for stream in (proc.stdin, proc.stdout):
            if stream is not None:
                stream.close()


def test_the_keeper_zeroes_at_once_when_its_pipe_closes(emu: Ea09Emulator) -> None:
    from gridbt.hw.drivers.ea09_serial import _start_keeper

    proc = _start_keeper(emu.port, 115200, 20.0, 500.0, 15.0)
    assert proc.stdin is not None and proc.stdout is not None
    os.write(proc.stdin.fileno(), moving_request())
    assert wait_for(lambda: emu.requests and not emu.requests[-1].is_zero)
    t0 = time.monotonic()
    proc.stdin.close()            # what a SIGKILL of gridbt does to the pipe
    assert proc.wait(timeout=3.0) == 0
    proc.stdout.close()
    assert emu.requests[-1].is_zero and emu.request_times[-1] - t0 < 0.1
    # the zero keeps the outputs and PID bytes; only +0 bit 0 and +2 change
    assert emu.raw_requests[-1][4:7] == b"\x00\x02\x00"
    assert emu.raw_requests[-1][11:14] == b"\xff\xff\xff"


def test_an_encoder_jump_no_motor_can_turn_is_an_error_naming_the_board(
        emu: Ea09Emulator) -> None:
    """#29.1: positions (reply bytes 26-29 for slave 0, +12..+15) that jump by a million
    ticks between two replies: no motor turns that fast (255·27 rpm is ~230 000 ticks/s)."""
    base = EA09Base(emu.port, cycle_ms=20)
    try:
        base.set_velocity(100.0, 0.0, 0.0)
        time.sleep(0.1)
        with emu.model._lock:
            emu.model._ticks[0] += 1_000_000
        with pytest.raises(BaseError, match=f"I/O board on {emu.port}: encoder 0 jumped"):
            t0 = time.monotonic()
            while time.monotonic() - t0 < 2.0:
                base.read()
                base.set_velocity(100.0, 0.0, 0.0)
                time.sleep(0.01)
    finally:
        base.close()
    assert emu.requests[-1].is_zero


def test_spi_error_bits_are_an_error_naming_the_board(base: EA09Base, emu: Ea09Emulator) -> None:
    """Misc-in bit 3 of slave 1 (reply byte 45) set, as the EA05 master does when slave 1's
    stop sequence came back wrong: the link latches an error naming the board and slave."""
    emu.state.spi_error = {1: 0b1000}
    assert wait_for(lambda: emu.model.last_reply is not None
                    and emu.model.last_reply[35 + 10] & 0x08)
    with pytest.raises(BaseError, match=r"EA05 \(firmware 670\) I/O board reports an SPI "
                                        r"error on slave 1 \(motor 1\)"):
        assert wait_for(lambda: base.read() is None, 1.0)


def test_robotino3_geometry_changes_the_wheel_speeds(emu: Ea09Emulator) -> None:
    """`geometry: robotino3` (controld3.conf: rw 0.060 m, rb 0.175 m, gear 32): 90 deg/s in
    place is m = rb·ω·60·gear/(2π·rw) = 0.175·(π/2)·5092.96 = 1400 rpm = 52 units of 27 rpm
    (robotino2 gives 29, see test_turn_request_bytes_on_the_wire)."""
    from gridbt.config import schema
    from gridbt.hw.factory import open_base
    from gridbt.hw.hardware import Ea09Config

    cfg = schema.load(Ea09Config, {"driver": "ea09", "port": emu.port, "cycle_ms": 20,
                                   "geometry": "robotino3"}, "base")
    base = open_base(cfg)
    try:
        base.set_velocity(0.0, 0.0, 90.0)
        assert wait_for(lambda: emu.requests[-1].speed == (52, 52, 52))
    finally:
        base.close()
