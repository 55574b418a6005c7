"""The link keeper on the direct serial link, in wall time: `gridbt run` (a process of its
own) on the EA09 emulator, which, like the published firmware, keeps its last set-point
on serial silence. SIGKILL or SIGSTOP of `gridbt run` mid-edge: a zero request is on the
wire within 0.7 s (the keeper's hold_ms is 500), the motors stop, and the keeper is gone."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from gridbt.app.compose import make_simulator
from gridbt.hw.emulators import EmulatedRobot
from gridbt.mission.loading import load_mission
from tests.conftest import LAB, ROOT

pytestmark = pytest.mark.hil


@pytest.fixture
def robot() -> Iterator[EmulatedRobot]:
    """The serial emulator as published: no silence stop on the board."""
    with EmulatedRobot(make_simulator(load_mission(LAB)), base="ea09") as rob:
        yield rob


def keepers(port: str) -> list[int]:
    """Pids of link keepers holding `port` (from /proc)."""
    out = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                argv = f.read().split(b"\0")
        except OSError:
            continue
        if b"gridbt.hw.drivers.keeper" in argv and port.encode() in argv:
            out.append(int(pid))
    return out


def first_zero_after(rob: EmulatedRobot, t: float, wait_s: float = 2.0) -> float | None:
    """Wall time of the first zero request at or after t (waiting up to wait_s for it)."""
    assert rob.model is not None
    end = time.monotonic() + wait_s
    while time.monotonic() < end:
        for at, req in zip(rob.model.request_times, rob.model.requests):
            if at >= t and req.is_zero:
                return at
        time.sleep(0.02)
    return None


def run_until_mid_edge(rob: EmulatedRobot, tmp_path: Path) -> subprocess.Popen[str]:
    """`gridbt run` as a process, returned once the robot is 300 mm along A->D."""
    sets = [a for s in rob.overrides() for a in ("--set", s)]
    p = subprocess.Popen([sys.executable, "-m", "gridbt", "run", str(LAB), "--no-display",
                          "--trace", str(tmp_path / "t.jsonl"), *sets], cwd=ROOT,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    y0 = rob.bridge.sim.true_pose().y
    end = time.monotonic() + 60
    while rob.bridge.sim.true_pose().y - y0 < 300:
        if p.poll() is not None or time.monotonic() > end:
            p.kill()
            raise AssertionError(f"the robot never got 300 mm along A->D: {p.stderr}")
        time.sleep(0.005)
    return p


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP], ids=["SIGKILL", "SIGSTOP"])
def test_a_killed_or_stopped_run_leaves_zero_on_the_wire(
        robot: EmulatedRobot, sig: int, tmp_path: Path) -> None:
    rob = robot
    assert rob.model is not None and rob.board is not None
    p = run_until_mid_edge(rob, tmp_path)
    try:
        assert not rob.model.last_request.is_zero  # driving A -> D
        assert keepers(rob.board.port)
        t_sig = time.monotonic()
        os.kill(p.pid, sig)
        zero = first_zero_after(rob, t_sig)
        assert zero is not None, "no zero request reached the board"
        print(f"{signal.Signals(sig).name}: zero on the wire {zero - t_sig:.3f} s later")
        assert zero - t_sig < 0.7
        time.sleep(0.3)
        # the board now holds zero: nothing moving came after it, the motors stand
        after = [r for t, r in zip(rob.model.request_times, rob.model.requests) if t >= zero]
        assert all(r.is_zero for r in after)
        assert rob.model.rpm == (0.0, 0.0, 0.0)
        end = time.monotonic() + 2.0
        while keepers(rob.board.port) and time.monotonic() < end:
            time.sleep(0.05)
        assert not keepers(rob.board.port), "the link keeper outlived its job"
    finally:
        p.kill()
        p.communicate(timeout=10)


def test_without_the_keeper_the_published_board_drives_on(robot: EmulatedRobot) -> None:
    """The control: one request written straight to the port and then silence (what a
    killed gridbt without a keeper leaves): the emulated board keeps turning."""
    import serial

    assert robot.model is not None and robot.board is not None
    # 47 bytes: 0-2 'REC', 3 master (bit3 PID), blocks at 4/14/24 (+0 bit0 brake off,
    # +1 bit1 positive, +2 speed 10 = 270 rpm, +7..+9 PID 255), block 3 at 34, 44-46 'rec'
    frame = bytearray(47)
    frame[0:3], frame[3], frame[44:47] = b"REC", 0x08, b"rec"
    for o in (4, 14, 24):
        frame[o], frame[o + 1], frame[o + 2] = 0x01, 0x02, 10
        frame[o + 7:o + 10] = b"\xff\xff\xff"
    with serial.Serial(robot.board.port, 115200, timeout=0.2) as port:
        port.write(bytes(frame))
        assert len(port.read(101)) == 101
    t0 = time.monotonic()
    time.sleep(1.0)
    assert first_zero_after(robot, t0, wait_s=0.0) is None
    assert robot.model.rpm == (270.0, 270.0, 270.0)
