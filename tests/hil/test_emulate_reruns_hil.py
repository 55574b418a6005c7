"""#28.1: one emulated robot serves any number of runs: a client that comes after the last
one left finds the robot back at the mission's start (and is told so), so two `gridbt
run`s on one emulator both succeed, for each driver. In wall time."""

from __future__ import annotations

import json
import time

import pytest

from gridbt.app.compose import make_simulator
from gridbt.cli import main as cli
from gridbt.hw.emulators import EmulatedRobot
from gridbt.hw.interfaces import Pose
from gridbt.mission.loading import load_mission
from tests.conftest import LAB

#: open: since the frame delay auto / arrival judge merge, REST runs in wall time end
#: arrival unsure (crossing not seen at I) in some runs
REST = pytest.param("rest", marks=pytest.mark.xfail(
    reason="REST in wall time: arrival unsure since the frame delay merge", run=False))

pytestmark = pytest.mark.hil

#: The REST robot here obeys its commands as sent: gridbt does not yet drive a robot that
#: shapes them (controld3's ramp) reliably in wall time; tests/hil/test_rest_shaped_hil.py
#: holds that case, marked xfail until it does.
UNSHAPED = None



@pytest.mark.parametrize("kind", ["ea09", "api1", REST])
def test_two_runs_on_one_emulator_both_succeed(kind: str,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    mission = load_mission(LAB)
    resets: list[Pose] = []
    with EmulatedRobot(make_simulator(mission), base=kind, speed_setting=UNSHAPED,
                       fresh=lambda: make_simulator(mission), on_reset=resets.append) as rob:
        sets = [a for s in rob.overrides() for a in ("--set", s)]
        results = []
        for run in range(2):
            if run:
                time.sleep(1.5)   # the next `gridbt run` starts (a new process takes longer)
            rc = cli.main(["run", str(LAB), "--no-display", "--json", *sets])
            out = capsys.readouterr()
            assert rc == 0, out.err + out.out
            results.append(json.loads(out.out))
            end = rob.bridge.sim.true_pose()
            assert abs(end.x - 2000) < 150 and abs(end.y - 2000) < 150   # really at I
    assert [r["status"] for r in results] == ["SUCCESS", "SUCCESS"]
    assert [r["final_node"] for r in results] == ["I", "I"]
    assert len(resets) == 1 and abs(resets[0].x) < 50 and abs(resets[0].y) < 50   # back at A
