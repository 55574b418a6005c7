"""The fault matrix's hardware rows: `gridbt run` on the real adapters against emulators (the
I/O board on a pty, an AXIS camera on loopback HTTP), in wall time. A fault comes once the
robot is 300 mm along A→D; each row asserts the reason, exit 1, the last request on the
serial link at zero speed with nothing but zero after the end record, and a complete
trace whose last record is the end. Signals are sent to a `gridbt run` process."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from gridbt.app.compose import make_simulator
from gridbt.cli import main as cli
from gridbt.executive.loop import Executive
from gridbt.hw.emulators import EmulatedRobot
from gridbt.mission.loading import load_mission
from tests.conftest import LAB, ROOT

pytestmark = pytest.mark.hil
ENV = "GRIDBT_TEST_HIL_PASSWORD"
PASSWORD = "hil-matrix-7f3a"
DEADLINE_S = 1.0  # hardware.camera.frame_timeout_s in these runs
IN_FLIGHT_S = 0.05  # a link cycle (20-50 ms): a command sent before the stop lands within it


@pytest.fixture
def robot(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch
          ) -> Iterator[EmulatedRobot]:
    """The robot on the serial emulator (or, parametrised indirectly, `api1` or `rest`)."""
    monkeypatch.setenv(ENV, PASSWORD)
    with EmulatedRobot(make_simulator(load_mission(LAB)), base=getattr(request, "param", "ea09"),
                       password=PASSWORD) as rob:
        yield rob


def args(rob: EmulatedRobot, trace: Path) -> list[str]:
    sets = list(rob.overrides())
    if rob.camera is not None:
        sets += [f"hardware.camera.password_env={ENV}",
                 f"hardware.camera.frame_timeout_s={DEADLINE_S}", "hardware.camera.retries=1"]
    return ["run", str(LAB), "--no-display", "--json", "--trace", str(trace),
            *[a for s in sets for a in ("--set", s)]]


def when_along(rob: EmulatedRobot, action: Callable[[], None], mm: float = 300.0
               ) -> tuple[threading.Thread, threading.Event, list[float]]:
    """Run `action` once the robot is `mm` along its first edge; returns (thread, stop, wall
    time of the fault)."""
    stop = threading.Event()
    at: list[float] = []

    def watch() -> None:
        y0 = rob.bridge.sim.true_pose().y
        while not stop.is_set():
            if rob.bridge.sim.true_pose().y - y0 > mm:
                at.append(time.monotonic())
                action()
                return
            time.sleep(0.005)

    thread = threading.Thread(target=watch)
    thread.start()
    return thread, stop, at


def check_end(rob: EmulatedRobot, summary: dict[str, Any], trace: Path, reason: str,
              end_wall: float | None) -> None:
    assert summary["status"] == "FAILURE"
    assert re.search(reason, summary["reason"]), summary["reason"]
    records = [json.loads(x) for x in trace.read_text().splitlines()]
    assert [r["tick"] for r in records] == list(range(1, summary["ticks"] + 1))
    assert all(r["status"] == "RUNNING" for r in records[:-1])
    end = records[-1]
    assert end["status"] == "FAILURE" and end["reason"] == summary["reason"]
    assert end["setpoint"] == [0.0, 0.0, 0.0]
    settle = time.monotonic() + 1.0  # the last bytes may still be on their way
    n = -1
    while time.monotonic() < settle and len(drives(rob)) != n:
        n = len(drives(rob))
        time.sleep(0.1)
    sent = drives(rob)
    assert sent and sent[-1][1], "the last drive command on the link is not zero"
    if end_wall is not None:  # one command already on its way may still land after it
        late = [zero for t, zero in sent if t >= end_wall + IN_FLIGHT_S]
        assert all(late), "a moving command went out after the end"


def drives(rob: EmulatedRobot) -> list[tuple[float, bool]]:
    """(time.monotonic(), is zero) of every drive command the emulated robot received."""
    if rob.model is not None:  # the I/O board: over the pty (ea09) or TCP (api1)
        return [(t, r.is_zero) for t, r in zip(rob.model.request_times, rob.model.requests)]
    assert rob.rest is not None  # a Robotino 4's omnidrive over HTTP
    return [(t, not any(v)) for t, v in rob.rest.drives]


def end_record_wall_time(monkeypatch: pytest.MonkeyPatch) -> list[float]:
    """The wall time the end record was made at (an observer added to the run)."""
    out: list[float] = []
    setup = Executive.setup

    def with_clock(self: Executive) -> None:
        setup(self)
        self.observers.append(lambda rec: out.append(time.monotonic()) if rec.ended else None)

    monkeypatch.setattr(Executive, "setup", with_clock)
    return out


def camera_fault(kind: str) -> Callable[[EmulatedRobot], None]:
    def fault(rob: EmulatedRobot) -> None:
        cam = rob.camera
        assert cam is not None
        if kind == "401":
            cam.fail_next(401, 100000)
        elif kind == "500":
            cam.fail_next(500, 100000)
        elif kind == "timeout":
            cam.latency_s = 30.0
        elif kind == "corrupt":
            cam.corrupt_next(100000, "splice")
        elif kind == "trickle":
            cam.trickle_s = 0.05
    return fault


def board_fault(kind: str) -> Callable[[EmulatedRobot], None]:
    def fault(rob: EmulatedRobot) -> None:
        assert rob.board is not None
        if kind == "silence":
            rob.board.silent = True
        else:
            rob.board.garbage_replies = True
    return fault


NO_FRAME = "no new frame from the camera"
ROWS = [
    ("serial silence", board_fault("silence"), r"I/O board not responding on /dev/"),
    ("serial garbage", board_fault("garbage"), r"I/O board not responding on .*bytes in all"),
    ("camera 401", camera_fault("401"), r"camera .*(refused|401)"),
    ("camera 500", camera_fault("500"), NO_FRAME),
    ("camera timeout", camera_fault("timeout"), NO_FRAME),
    ("camera corrupt frames", camera_fault("corrupt"), NO_FRAME),
    ("camera trickling", camera_fault("trickle"), NO_FRAME),
]


@pytest.mark.parametrize("fault,reason", [pytest.param(f, r, id=n) for n, f, r in ROWS])
def test_hardware_fault_ends_named_stopped_and_traced(
        fault: Callable[[EmulatedRobot], None], reason: str, robot: EmulatedRobot,
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    trace = tmp_path / "trace.jsonl"
    end_wall = end_record_wall_time(monkeypatch)
    thread, stop, at = when_along(robot, lambda: fault(robot))
    try:
        code = cli.main(args(robot, trace))
    finally:
        stop.set()
        thread.join()
        if robot.camera is not None:
            robot.camera.trickle_s = 0.0
            robot.camera.latency_s = 0.0
    out = capsys.readouterr()
    assert at, "the fault never came"
    assert code == 1, out.err
    summary = json.loads(out.out)
    check_end(robot, summary, trace, reason, end_wall[0] if end_wall else None)
    # named within the camera deadline (or the board's silent_ms) plus a frame and a tick
    took = end_wall[0] - at[0]
    print(f"{summary['reason']}: {took:.2f} s after the fault")
    assert took <= DEADLINE_S + 0.6 + 0.1, took
    assert PASSWORD not in out.out + out.err + trace.read_text()


@pytest.mark.parametrize("robot,signals,reason", [
    ("ea09", (signal.SIGTERM,), "terminated"), ("ea09", (signal.SIGHUP,), "terminated"),
    ("ea09", (signal.SIGINT, signal.SIGINT), "quit"), ("api1", (signal.SIGTERM,), "terminated"),
    ("rest", (signal.SIGTERM,), "terminated"),
    # #29 item 3: a second signal while the run ends, stops and prints (a float: a pause, s)
    ("ea09", (signal.SIGTERM, 0.2, signal.SIGTERM), "terminated"),
    ("ea09", (signal.SIGINT, 0.1, signal.SIGTERM), "quit"),
    ("ea09", (signal.SIGHUP, 0.06, signal.SIGHUP, 0.3, signal.SIGINT), "terminated")],
    ids=["serial SIGTERM", "serial SIGHUP", "serial SIGINT twice", "TCP SIGTERM",
         "HTTP SIGTERM", "serial SIGTERM, SIGTERM 0.2 s later",
         "serial SIGINT, SIGTERM 0.1 s later", "serial SIGHUP, SIGHUP, SIGINT"],
    indirect=["robot"])
def test_signals_end_a_run_with_zero_on_the_wire(
        signals: tuple[int | float, ...], reason: str, robot: EmulatedRobot,
        tmp_path: Path) -> None:
    """SIGTERM (or SIGHUP, or Ctrl-C twice) to `gridbt run` on the serial emulator (and
    SIGTERM on the TCP and HTTP robots): the last drive command on the link has zero speed;
    exit 1; the summary printed; the trace complete."""
    trace = tmp_path / "trace.jsonl"
    p = subprocess.Popen([sys.executable, "-m", "gridbt", *args(robot, trace)], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sent: list[float] = []

    def kill() -> None:
        for s in signals:
            if isinstance(s, float):
                time.sleep(s)
                continue
            p.send_signal(s)
            if not sent:
                sent.append(time.monotonic())

    thread, stop, at = when_along(robot, kill)
    try:
        out, err = p.communicate(timeout=60)
    finally:
        stop.set()
        thread.join()
        if p.poll() is None:
            p.kill()
    assert sent, "the robot never got going"
    assert p.returncode == 1, err
    summary = json.loads(out)
    # everything on the wire a tick (50 ms) and a board cycle after the signal is zero
    check_end(robot, summary, trace, f"^{reason}$", sent[0] + 0.05)  # and a tick
    assert "Traceback" not in err
