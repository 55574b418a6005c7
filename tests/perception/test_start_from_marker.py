"""`start: {from_marker: true}`: the run starts from the node and heading the marker under
the camera gives (ground truth: where the simulator put the robot), and is refused before
anything moves when no marker says (the heading from a marker: test_markers.py)."""

from __future__ import annotations

import json

import pytest

from gridbt.app.runner import RunOptions, run_mission
from gridbt.errors import ConfigError, InputError
from gridbt.mission.loading import load_mission
from tests.conftest import MISSIONS

LAB_MARKERS = MISSIONS / "lab_markers.yaml"


def test_the_run_starts_where_the_marker_says(tmp_path, capsys):
    """The mission expects the robot on A facing N; it stands on D (1000 mm forward): the
    marker of D puts the run there, the route is planned from D, and the robot ends on G by
    ground truth. The loaded mission is not changed."""
    mission = load_mission(LAB_MARKERS, ["start.from_marker=true", "goal.node=G",
                                         "sim.start_error=[1000, 0, 0]"])
    trace = tmp_path / "run.jsonl"
    summary, ex = run_mission(mission, RunOptions(trace=str(trace)))
    assert summary.status == "SUCCESS", summary.reason
    assert list(summary.route or []) == ["D", "G"]
    assert ex.final_truth["final_error_mm"] <= 20.0
    assert mission.start.node == "A"
    first = json.loads(trace.read_text().splitlines()[0])
    assert first["start_from_marker"]["marker"] == 3
    assert (first["start_from_marker"]["node"], first["start_from_marker"]["heading_deg"]) \
        == ("D", 90.0)
    assert "marker 3 (node D) puts the robot at D facing N, not A facing N" \
        in capsys.readouterr().err


def test_no_marker_in_view_is_refused_before_moving():
    """Half an edge past A no marker is in view: refused, naming what is missing."""
    mission = load_mission(LAB_MARKERS, ["start.from_marker=true",
                                         "sim.start_error=[500, 0, 0]"])
    with pytest.raises(InputError, match=r"from_marker: true, but the camera sees none of "
                                         r"grid .*'s 9 markers"):
        run_mission(mission)


def test_a_grid_without_markers_is_refused_with_one_line_exit_2(capsys):
    from gridbt.cli.main import main

    assert main(["run", str(MISSIONS / "lab_a_to_i.yaml"), "--set",
                 "start.from_marker=true"]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gridbt: error: "), err
    assert "start.from_marker: grid lab3x3 has no markers to start from" in lines[0]


def test_from_marker_must_be_true_or_false():
    with pytest.raises(ConfigError, match=r"start\.from_marker.*expected true or false"):
        load_mission(LAB_MARKERS, ["start.from_marker=yes please"])

