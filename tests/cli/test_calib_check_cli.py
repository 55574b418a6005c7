"""`gridbt calib check MISSION`: the straight line ahead of the start and back, the
camera's height, pitch and yaw error and the frame delay printed (issue #24.2)."""

from __future__ import annotations

import json

import pytest

from gridbt.app.calib_check import line_ahead
from gridbt.cli.main import main
from gridbt.mission.loading import load_mission
from tests.conftest import ROOT

LAB = str(ROOT / "missions" / "lab_a_to_i.yaml")


def test_the_line_ahead_of_the_lab_start_is_a_d_g():
    assert line_ahead(load_mission(LAB)) == ["A", "D", "G"]
    assert line_ahead(load_mission(LAB, ["start={node: A, heading: E}"])) == ["A", "B", "C"]


def test_no_edge_ahead_is_one_line_and_exit_2(capsys):
    assert main(["calib", "check", LAB, "--set", "start={node: A, heading: S}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("gridbt: error: ")
    assert "no edge straight ahead of A" in err[0]


@pytest.mark.slow
def test_calib_check_finds_a_camera_40_mm_higher(capsys):
    """A→D→G and back on the simulator with its camera 40 mm higher than calibrated (focal
    length exact): the printed height error within a third of 40 mm; the yaw error (the
    lab day's 0.3°) within a third plus 0.1° (the crab angle's resolution on two runs)."""
    code = main(["calib", "check", LAB, "--json", "--set", "sim.camera.height_error_mm=40",
                 "--set", "sim.camera.focal_error=0"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["route"] == ["A", "D", "G", "D", "A"], out
    check = out["calibration_check"]
    assert check["sound"] and abs(check["height_error_mm"] - 40.0) <= 40.0 / 3.0, check
    assert abs(check["yaw_error_deg"] - 0.3) <= 0.1 + 0.3 / 3.0, check
