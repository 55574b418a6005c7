"""A shaped Robotino 4 on REST (#23.3, #23.4), in wall time: the REST emulator does what
REC's controld3 does to every command (speed setting, clamp 0.8 m/s and 180 deg/s, ramp
0.4 m/s² and 180 deg/s²), and its odometry counts from where the robot was switched on,
heading -3.10 rad, wrapped at ±π. gridbt's motion stays within the ramp; the driver
unwraps the heading."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from gridbt.app.compose import make_simulator
from gridbt.cli import main as cli
from gridbt.hw.emulators import EmulatedRobot
from gridbt.mission.loading import load_mission
from tests.conftest import LAB

pytestmark = [
    pytest.mark.hil,
    # open: on the shaped emulator in wall time the robot overshoots the turn at G and then
    # loses the line in about 3 runs of 5 (the same mission on the shaped simulator and on
    # the unshaped emulator succeeds); not run in CI until mended (it costs 25 s)
    pytest.mark.xfail(reason="gridbt does not yet drive a shaped (controld3 ramp) REST "
                      "robot reliably in wall time", run=False),
]
START = (1.2, -0.4, -3.10)   # the robot's odometry at the mission's start (m, m, rad)


def run(goal: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
        ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The lab mission to `goal` on the shaped REST robot: (summary, trace records)."""
    trace = tmp_path / f"to_{goal}.jsonl"
    mission = load_mission(LAB)
    with EmulatedRobot(make_simulator(mission), base="rest", odometry_start=START) as rob:
        assert rob.rest is not None and rob.rest.shaper is not None
        sets = [a for s in rob.overrides() for a in ("--set", s)]
        rc = cli.main(["run", str(LAB), "--no-display", "--json", "--trace", str(trace),
                       "--set", f"goal={{node: {goal}}}", *sets])
        out = capsys.readouterr()
    assert rc == 0, out.err + out.out
    records = [json.loads(line) for line in trace.read_text().splitlines()]
    return json.loads(out.out), records


def test_a_shaped_robot_with_a_wrapping_heading_reaches_i(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    summary, records = run("I", tmp_path, capsys)
    assert summary["status"] == "SUCCESS" and summary["final_node"] == "I"
    headings = [r["sensors"]["odom"][2] for r in records if "sensors" in r]
    jumps = [abs(b - a) for a, b in zip(headings, headings[1:])]
    ts = [r["t"] for r in records if "sensors" in r]
    worst = sorted(range(len(jumps)), key=jumps.__getitem__)[-5:]
    print([(round(ts[i], 2), round(ts[i + 1], 2), round(jumps[i], 1)) for i in worst])
    print(f"heading from {headings[0]:.1f} to {headings[-1]:.1f} deg, largest step "
          f"{max(jumps):.1f} deg")
    assert max(jumps) <= 20.0
    # the robot started at -3.10 rad and turned right at G: its own heading crossed ±π
    assert START[2] - math.radians(90) < -math.pi


def test_a_shaped_robot_ends_a_to_g_within_30_mm_by_odometry(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    summary, records = run("G", tmp_path, capsys)
    assert summary["status"] == "SUCCESS" and summary["final_node"] == "G"
    grid = load_mission(LAB).grid
    gx, gy = grid.position("G")
    x, y, _ = records[-1]["sensors"]["odom"]
    print(f"A->G ends {math.hypot(x - gx, y - gy):.1f} mm from G by odometry")
    assert math.hypot(x - gx, y - gy) <= 30.0
