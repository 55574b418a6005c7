"""The sweep classes of issue #24 at small size (one seed each, the lab mission): a run
that reports SUCCESS ends within 50 mm of the goal by the simulator's ground truth. A
disturbed run may fail (`arrival unsure`, `line lost`), but never succeed off the goal.

Known gaps (xfail, not strict): a camera 40 mm higher than calibrated scales every
crossing's distance the same way, so its sightings agree with each other and with dead
reckoning from the previous node (which it placed with the same error): the stop lands
45-63 mm short; frames stamped on arrival at 230 ms put the sightings off by speed x the
stamp's error, drifting like the bad day's 2.5° of pitch (0.2 mm/mm). Both need the
calibration self-check and the measured frame delay (#24.2, #24.3), not done yet.
"""

from __future__ import annotations

import pytest

from gridbt.app.runner import RunOptions, run_mission
from gridbt.mission.loading import load_mission
from tests.conftest import ROOT

pytestmark = pytest.mark.slow

LAB = ROOT / "missions" / "lab_a_to_i.yaml"
BAD_DAY = ROOT / "missions" / "lab_bad_day.yaml"
KNOWN = pytest.mark.xfail(reason="needs the calibration self-check / measured frame delay "
                          "(#24.2, #24.3)", strict=False)

CLASSES = [
    pytest.param(LAB, ("sim.camera.height_error_mm=40",), id="high40"),
    pytest.param(LAB, ("sim.camera.height_error_mm=-40",), id="low40"),
    pytest.param(LAB, ("sim.camera.pitch_error_deg=8",), id="pitch8"),
    pytest.param(LAB, ("sim.camera.pitch_error_deg=-8",), id="pitch-8"),
    pytest.param(LAB, ("sim.camera.yaw_error_deg=8",), id="yaw8"),
    pytest.param(LAB, ("sim.camera.stamp=arrival",), id="arrive230"),
    pytest.param(LAB, ("sim.camera.stamp=arrival", "sim.camera.latency_ms=1000"),
                 id="arrive1s"),
    pytest.param(LAB, ("sim.body.traction_mm_s2=400",), id="slip400"),
    pytest.param(LAB, ("sim.camera.brightness=0.35",), id="dark035"),
    pytest.param(LAB, ("sim.camera.noise_std=80",), id="noise80"),
    pytest.param(BAD_DAY, ("control.speed_mm_s=900",), id="badday900"),
]


@pytest.mark.parametrize("mission, overrides", CLASSES)
def test_no_success_more_than_50_mm_off(mission, overrides):
    summary, _ = run_mission(load_mission(mission, [*overrides, "sim.seed=1"]), RunOptions())
    j = summary.to_json()
    if summary.status == "SUCCESS":
        assert j["final_error_mm"] <= 50.0, j
    else:
        assert summary.reason, j


def test_a_98_m_run_keeps_count_and_lands():
    """Corner to corner across a 50x50 grid at 1000 mm (two straight runs of 49 m through
    48 nodes each, one turn, issue #24.4): progress counted along the tape (not projected
    on a start heading that odometry's drift turns ~15° over 49 m) passes every node in
    order and stops on the goal (measured: SUCCESS, 4.8 mm, 168 s, 98.0 m)."""
    summary, _ = run_mission(load_mission(ROOT / "missions" / "floor50x50.yaml"), RunOptions())
    j = summary.to_json()
    assert summary.status == "SUCCESS", j["detail"]
    assert j["driven_route"] == j["route"] and len(j["route"]) == 99
    assert j["final_error_mm"] <= 50.0
