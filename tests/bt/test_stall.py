"""#29.2: a commanded motion with no measured motion ends with `stalled`, naming what
stopped counting, zero on the wire and a complete trace (the simulator's encoders stop
counting mid-mission: `sim.faults.encoders_stop_s`)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gridbt.cli import main as cli
from tests.conftest import LAB


@pytest.mark.parametrize("stop_s", [3.0, 8.0], ids=["on an edge", "around the turn at G"])
def test_encoders_that_stop_counting_end_the_mission_as_stalled(
        stop_s: float, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    trace = tmp_path / "t.jsonl"
    rc = cli.main(["run", str(LAB), "--no-display", "--json", "--trace", str(trace),
                   "--set", f"sim.faults.encoders_stop_s={stop_s}"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 1
    assert summary["reason"].startswith("stalled: the encoders stopped counting for 2.0 s")
    assert summary["time_s"] <= stop_s + 2.0 + 0.2   # stall_s and a few ticks
    records = [json.loads(x) for x in trace.read_text().splitlines()]
    assert [r["tick"] for r in records] == list(range(1, summary["ticks"] + 1))
    assert records[-1]["status"] == "FAILURE" and records[-1]["reason"] == summary["reason"]
    assert records[-1]["setpoint"] == [0.0, 0.0, 0.0]


def test_a_robot_that_moves_is_never_stalled(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """The same mission without the fault, on a shaped body at the medium speed setting
    (every command scaled by 0.75: the robot moves less than asked), still succeeds."""
    rc = cli.main(["run", str(LAB), "--no-display", "--json",
                   "--set", "sim.body.robot_shaping=robotino4",
                   "--set", "sim.body.speed_setting=medium"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0 and summary["status"] == "SUCCESS", summary
