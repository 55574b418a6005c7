"""Hardware in the loop on one machine: `gridbt run` on the real adapters (EA09 over a pty,
VAPIX over loopback HTTP) against emulators coupled to the simulator. Runs in wall time."""

from __future__ import annotations

import json
import logging
import secrets
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from gridbt import cli
from gridbt.compose import make_simulator
from gridbt.hw.emulators import EmulatedRobot
from gridbt.mission import load_mission

ROOT = Path(__file__).resolve().parent.parent
LAB = str(ROOT / "missions" / "lab_a_to_i.yaml")
ENV = "GRIDBT_TEST_HIL_PASSWORD"

pytestmark = pytest.mark.hil


@pytest.fixture
def robot(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[EmulatedRobot, str]]:
    password = "hil-" + secrets.token_hex(8)
    monkeypatch.setenv(ENV, password)
    before = set(threading.enumerate())
    with EmulatedRobot(make_simulator(load_mission(LAB)), password=password) as rob:
        yield rob, password
    end = time.monotonic() + 3.0
    while time.monotonic() < end and not set(threading.enumerate()) <= before:
        time.sleep(0.02)
    assert set(threading.enumerate()) <= before, "threads leaked"


def run_args(rob: EmulatedRobot, *extra: str) -> list[str]:
    sets = [a for s in rob.overrides() for a in ("--set", s)]
    return ["run", LAB, "--no-display", *sets, "--set", f"hardware.camera.password_env={ENV}",
            *extra]


def test_lab_mission_reaches_i_through_both_emulators(
        robot: tuple[EmulatedRobot, str], tmp_path: Path, capsys: pytest.CaptureFixture[str],
        caplog: pytest.LogCaptureFixture) -> None:
    rob, password = robot
    caplog.set_level(logging.DEBUG)
    trace = tmp_path / "trace.jsonl"
    rc = cli.main(run_args(rob, "--json", "--trace", str(trace)))
    out = capsys.readouterr()
    assert rc == 0, out.err
    summary = json.loads(out.out)
    assert summary["status"] == "SUCCESS" and summary["final_node"] == "I"
    assert summary["route"] == ["A", "D", "G", "H", "I"]
    pose = rob.bridge.sim.true_pose()
    assert abs(pose.x - 2000) < 150 and abs(pose.y - 2000) < 150  # the real robot is at I
    assert len(rob.board.requests) > 500  # the adapter exchanged at its 20 ms cycle
    assert rob.camera.frames_served > 50
    assert rob.board.last_request.is_zero
    assert any(scheme == "digest" for _, scheme, _ in rob.camera.log)
    text = trace.read_text() + out.out + out.err + caplog.text
    assert password not in text


def test_silent_board_mid_edge_fails_the_run(robot: tuple[EmulatedRobot, str],
                                             capsys: pytest.CaptureFixture[str]) -> None:
    rob, _ = robot
    went_silent: list[float] = []
    n_before: list[int] = []
    stop = threading.Event()

    def silence_mid_edge() -> None:
        start_y = rob.bridge.sim.true_pose().y
        while not stop.is_set():
            if rob.bridge.sim.true_pose().y - start_y > 300:  # driving A -> D
                n_before.append(len(rob.board.requests))
                went_silent.append(time.monotonic())
                rob.board.silent = True
                return
            time.sleep(0.01)

    watcher = threading.Thread(target=silence_mid_edge)
    watcher.start()
    try:
        t0 = time.monotonic()
        rc = cli.main(run_args(rob))
        elapsed = time.monotonic() - t0
    finally:
        stop.set()
        watcher.join()
    err = capsys.readouterr().err
    assert went_silent, "the robot never got 300 mm along the first edge"
    assert rc == 1
    assert "I/O board not responding" in err and rob.port in err
    assert elapsed < went_silent[0] - t0 + 3.0  # the mission stopped promptly
    after = rob.board.requests[n_before[0]:]
    assert not after or after[-1].is_zero
    times = rob.board.request_times[n_before[0]:]
    late = [r for r, t in zip(after, times) if t > went_silent[0] + 0.6]
    assert all(r.is_zero for r in late)  # once the error latched, only zero set-points
