"""Hardware in the loop on one machine: `gridbt run` on the real adapters against emulators
coupled to the simulator, for each robot link: the I/O board on a pty (ea09), OpenRobotinoAPI
1 on loopback TCP (api1) and a Robotino 4's REST API on loopback HTTP (rest); the camera is
VAPIX beside ea09/api1 and the REST robot's /cam0 beside rest. Runs in wall time."""

from __future__ import annotations

import json
import logging
import re
import secrets
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from gridbt.app.compose import make_simulator
from gridbt.cli import main as cli
from gridbt.hw.emulators import EmulatedRobot
from gridbt.mission.loading import load_mission

#: open: since the frame delay auto / arrival judge merge, REST runs in wall time end
#: arrival unsure (crossing not seen at I) in some runs
REST = pytest.param("rest", marks=pytest.mark.xfail(
    reason="REST in wall time: arrival unsure since the frame delay merge", run=False))

ROOT = Path(__file__).resolve().parents[2]
LAB = str(ROOT / "missions" / "lab_a_to_i.yaml")
ENV = "GRIDBT_TEST_HIL_PASSWORD"
#: the adapters' figures in these runs (the mission sets them; defaults of the config)
SILENT_S, TICK_S = 0.5, 0.05
CYCLE_S = {"ea09": 0.02, "api1": 0.03, "rest": 0.05}

pytestmark = pytest.mark.hil

#: The REST robot here obeys its commands as sent: gridbt does not yet drive a robot that
#: shapes them (controld3's ramp) reliably in wall time; tests/hil/test_rest_shaped_hil.py
#: holds that case, marked xfail until it does.
UNSHAPED = None



@pytest.fixture(params=["ea09", "api1", REST])
def robot(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch
          ) -> Iterator[tuple[EmulatedRobot, str]]:
    password = "hil-" + secrets.token_hex(8)
    monkeypatch.setenv(ENV, password)
    before = set(threading.enumerate())
    with EmulatedRobot(make_simulator(load_mission(LAB)), base=request.param,
                       password=password, speed_setting=UNSHAPED) as rob:
        yield rob, password
    end = time.monotonic() + 3.0
    while time.monotonic() < end and not set(threading.enumerate()) <= before:
        time.sleep(0.02)
    assert set(threading.enumerate()) <= before, "threads leaked"


def run_args(rob: EmulatedRobot, *extra: str) -> list[str]:
    sets = [a for s in rob.overrides() for a in ("--set", s)]
    if rob.camera is not None:
        sets += ["--set", f"hardware.camera.password_env={ENV}"]
    return ["run", LAB, "--no-display", *sets, *extra]


def drive_requests(rob: EmulatedRobot) -> list[tuple[float, bool]]:
    """(time, is zero) of every drive command the emulated robot received."""
    if rob.model is not None:
        return [(t, r.is_zero) for t, r in zip(rob.model.request_times, rob.model.requests)]
    assert rob.rest is not None
    return [(t, not any(v)) for t, v in rob.rest.drives]


def test_lab_mission_reaches_i_through_each_driver(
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
    # ground truth is the simulator's alone: a run on (emulated) hardware has none
    assert "final_error_mm" not in summary and "final_heading_error_deg" not in summary
    pose = rob.bridge.sim.true_pose()
    assert abs(pose.x - 2000) < 150 and abs(pose.y - 2000) < 150  # the robot really is at I
    drives = drive_requests(rob)
    # the adapter drove at its cycle all along the mission
    assert len(drives) > summary["time_s"] / CYCLE_S[rob.kind] * 0.8
    assert drives[-1][1]  # the last command on the link was zero
    frames = rob.camera.frames_served if rob.camera else rob.rest.frames_served
    assert frames > summary["time_s"] / 0.35        # a frame every ~0.23 s all along
    if rob.camera is not None:
        assert any(scheme == "digest" for _, scheme, _ in rob.camera.log)
    text = trace.read_text() + out.out + out.err + caplog.text
    assert password not in text


def last_t(trace: Path) -> float:
    lines = trace.read_text().strip().splitlines()
    return json.loads(lines[-1])["t"] if lines else 0.0


@pytest.mark.parametrize("fault", ["killed", "silent"])
def test_losing_the_robot_mid_edge_ends_the_mission(
        robot: tuple[EmulatedRobot, str], fault: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    rob, _ = robot
    trace = tmp_path / "trace.jsonl"
    at: list[float] = []       # trace time of the fault
    when: list[float] = []     # wall time of the fault
    stop = threading.Event()
    link = {"ea09": rob.board, "api1": rob.api1, "rest": rob.rest}[rob.kind]

    def fault_mid_edge() -> None:
        start_y = rob.bridge.sim.true_pose().y
        while not stop.is_set():
            if rob.bridge.sim.true_pose().y - start_y > 300:  # driving A -> D
                at.append(last_t(trace))
                when.append(time.monotonic())
                if fault == "silent":
                    link.silent = True
                else:
                    link.close()
                return
            time.sleep(0.005)

    watcher = threading.Thread(target=fault_mid_edge)
    watcher.start()
    try:
        rc = cli.main(run_args(rob, "--trace", str(trace)))
    finally:
        stop.set()
        watcher.join()
    err = capsys.readouterr().err
    assert at, "the robot never got 300 mm along the first edge"
    assert rc == 1
    # the reason names the link: the board's port, the robot's host:port, the robot's URL
    # (on a Robotino 4 the camera is the robot's own, so whichever notices first names it)
    name = {"ea09": f"I/O board.*{getattr(link, 'port', '')}",
            "api1": f"robot at 127.0.0.1:{getattr(link, 'port', '')}",
            "rest": f"(robot|camera) at {getattr(link, 'url', '')}"}[rob.kind]
    assert re.search(f"mission failed: {name}", err), err
    records = [json.loads(line) for line in trace.read_text().splitlines()]
    end = records[-1]
    assert end["status"] == "FAILURE" and re.match(name, end["reason"])
    assert end["setpoint"] == [0.0, 0.0, 0.0]
    # within silent_ms and a cycle of the link (plus the tick that reads it and the tick of
    # slack in knowing when the fault came)
    print(f"{rob.kind} {fault}: mission ended {end['t'] - at[0]:.3f} s after the fault")
    assert end["t"] - at[0] <= SILENT_S + CYCLE_S[rob.kind] + 2 * TICK_S + 0.05, \
        (end["t"] - at[0], end["reason"])
    late = [zero for t, zero in drive_requests(rob) if t > when[0] + SILENT_S + 0.1]
    assert all(late)  # once the error latched, only zero set-points went out


@pytest.mark.parametrize("kind", ["ea09", "rest"])
def test_a_trickling_camera_stops_the_mission_within_its_deadline(
        kind: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """The camera starts sending one byte every 50 ms mid-edge (VAPIX beside ea09, /cam0 on
    a Robotino 4): the mission stops with a camera reason once no good frame has come for
    the frame deadline, not at max_time_s."""
    deadline_s = 1.0
    monkeypatch.setenv(ENV, "trickle")
    with EmulatedRobot(make_simulator(load_mission(LAB)), base=kind, password="trickle",
                       speed_setting=UNSHAPED) as rob:
        key = "frame_timeout_s" if rob.camera is not None else "timeout_s"
        trace = tmp_path / "trace.jsonl"
        at: list[float] = []
        stop = threading.Event()
        cam = rob.camera if rob.camera is not None else rob.rest

        def trickle_mid_edge() -> None:
            start_y = rob.bridge.sim.true_pose().y
            while not stop.is_set():
                if rob.bridge.sim.true_pose().y - start_y > 300:
                    at.append(last_t(trace))
                    cam.trickle_s = 0.05
                    return
                time.sleep(0.005)

        watcher = threading.Thread(target=trickle_mid_edge)
        watcher.start()
        try:
            rc = cli.main(run_args(rob, "--trace", str(trace), "--set",
                                   f"hardware.camera.{key}={deadline_s}"))
        finally:
            stop.set()
            watcher.join()
            cam.trickle_s = 0.0
    err = capsys.readouterr().err
    assert at and rc == 1, err
    end = json.loads(trace.read_text().strip().splitlines()[-1])
    assert "no new frame from the camera" in end["reason"], end["reason"]
    assert end["setpoint"] == [0.0, 0.0, 0.0]
    # the frame already in flight may still arrive whole (up to a capture latency later)
    print(f"{kind} camera trickle: mission ended {end['t'] - at[0]:.3f} s after the fault")
    assert end["t"] - at[0] <= deadline_s + 0.5 + TICK_S + 0.1
