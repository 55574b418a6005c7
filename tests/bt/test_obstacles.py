"""Obstacles and re-planning on the simulator (issue: obstacles and re-planning)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import py_trees
import pytest

from gridbt.app.runner import RunOptions, run_mission
from gridbt.bt.obstacles import ObstacleAhead
from gridbt.mission.loading import load_mission
from tests.conftest import mission_path


def run(path, tmp_path, overrides=()):
    py_trees.blackboard.Blackboard.clear()
    mission = load_mission(path, list(overrides))
    trace = tmp_path / "trace.jsonl"
    summary, ex = run_mission(mission, RunOptions(trace=str(trace)))
    records = [json.loads(line) for line in trace.read_text().splitlines()]
    events = [e for r in records for e in r.get("events", [])]
    return summary, ex, records, events


def min_clearance_mm(ex, mission) -> float:
    """Closest the robot body came to any obstacle (ground truth path)."""
    body = mission.sim.body.radius_mm
    return min(o.distance_mm(x, y) - body for o in mission.obstacles
               for x, y in ex.ground_truth.path)


def test_box_on_dg_stop_return_to_d_replan_reach_i(tmp_path):
    summary, ex, records, events = run(mission_path("lab_obstacle_dg"), tmp_path)
    assert summary.status == "SUCCESS", summary.reason
    assert summary.final_node == "I" and summary.replans == 1
    j = summary.to_json()
    assert j["contacts"] == 0 and j["blocked_edges"] == [["D", "G"], ["G", "D"]]
    assert min_clearance_mm(ex, ex.mission) > 50.0  # stopped before it, never touched
    kinds = [e["event"] for e in events]
    assert kinds.index("obstacle") < kinds.index("blocked") < kinds.index("replanned")
    replanned = next(e for e in events if e["event"] == "replanned")
    assert replanned["route"][0] == "D" and "G" not in replanned["route"]
    # the re-plan waited the configured 5 s with the robot stopped
    t_obs = next(e["t"] for e in events if e["event"] == "obstacle")
    t_blk = next(e["t"] for e in events if e["event"] == "blocked")
    assert 5.0 <= t_blk - t_obs <= 5.3
    waiting = [r for r in records if t_obs + 0.6 <= r["t"] < t_blk]
    assert all(r["setpoint"] == [0.0, 0.0, 0.0] for r in waiting)
    assert ex.mtree.routes[0] == ["A", "D", "G", "H", "I"]
    assert ex.mtree.route.children[0].name == "Turn right at D"  # the subtree was replaced


def test_obstacle_that_leaves_in_time_causes_no_replan(tmp_path):
    summary, ex, records, events = run(mission_path("lab_obstacle_passing"), tmp_path)
    assert summary.status == "SUCCESS"
    assert summary.replans == 0 and summary.route == ["A", "D", "G", "H", "I"]
    kinds = [e["event"] for e in events]
    assert "obstacle" in kinds and "obstacle cleared" in kinds and "blocked" not in kinds
    assert summary.to_json()["contacts"] == 0


def test_obstacles_cutting_every_route_fail_with_no_route(tmp_path):
    summary, ex, records, events = run(mission_path("lab_boxed_in"), tmp_path)
    assert summary.status == "FAILURE" and summary.reason == "no route"
    j = summary.to_json()
    assert "A→D" in j["detail"] and "A→B" in j["detail"]
    assert j["contacts"] == 0 and min_clearance_mm(ex, ex.mission) > 50.0
    assert records[-1]["setpoint"] == [0.0, 0.0, 0.0]


def test_no_route_exits_1_on_the_command_line():
    p = subprocess.run([sys.executable, "-m", "gridbt", "run", mission_path("lab_boxed_in"),
                        "--json"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 1
    out = json.loads(p.stdout)
    assert out["reason"] == "no route" and len(out["blocked_edges"]) == 4


def test_replan_limit(tmp_path):
    summary, ex, records, events = run(mission_path("lab_obstacle_dg"), tmp_path,
                                       ["replan.max=0"])
    assert summary.status == "FAILURE" and summary.reason == "no route"
    assert "re-plan limit" in summary.to_json()["detail"]


def test_ten_by_ten_grid_with_fastest_replans_around_obstacles(tmp_path):
    summary, ex, records, events = run(mission_path("floor10x10_obstacles"), tmp_path)
    assert summary.status == "SUCCESS", summary.reason
    assert summary.final_node == "r9c9"
    assert summary.replans >= 1
    replans = [e for e in events if e["event"] == "replanned"]
    assert len(replans) == summary.replans  # every re-plan is in the trace
    assert summary.to_json()["contacts"] == 0


def test_bumper_policy_replan_backs_off_and_replans(tmp_path):
    # A box appears just in front of the robot; the IR threshold is below the sensors'
    # 40 mm minimum, so only the bumper can tell.
    box = "{shape: box, center_mm: [0, 800], size_mm: [300, 300], appear_s: 1.0}"
    summary, ex, records, events = run(mission_path("lab_a_to_i"), tmp_path, [
        f"obstacles=[{box}]", "guards.on_collision=replan", "guards.obstacle_m=0.01"])
    assert summary.status == "SUCCESS", summary.reason
    j = summary.to_json()
    assert j["contacts"] >= 1 and summary.replans == 1
    assert ["A", "D"] in j["blocked_edges"]
    kinds = [e["event"] for e in events]
    assert "contact" in kinds and "backing off" in kinds


def test_bumper_policy_stop_is_the_default(tmp_path):
    box = "{shape: box, center_mm: [0, 800], size_mm: [300, 300], appear_s: 1.0}"
    summary, ex, records, events = run(mission_path("lab_a_to_i"), tmp_path, [
        f"obstacles=[{box}]", "guards.obstacle_m=0.01"])
    assert summary.status == "FAILURE" and summary.reason == "collision"


@pytest.mark.parametrize("bad,needle", [
    ("obstacles=[{shape: box, center_mm: [0, 1]}]", "size_mm"),
    ("obstacles=[{shape: blob, center_mm: [0, 1], radius_mm: 3}]", "obstacles[0].shape"),
    ("obstacles=[{shape: cylinder, center_mm: [0, 1], radius_mm: 3, colour: red}]",
     "obstacles[0].colour"),
    ("replan.max=-1", "replan.max"),
])
def test_bad_obstacle_sections_are_one_line_errors(bad, needle, capsys):
    from gridbt.cli.main import main

    code = main(["run", mission_path("lab_a_to_i"), "--set", bad])
    err = capsys.readouterr().err
    assert code == 2 and needle in err, err
    assert len(err.strip().splitlines()) == 1


def forward_filter(readings: list[float]) -> list[float]:
    py_trees.blackboard.Blackboard.clear()
    mission = load_mission(mission_path("lab_a_to_i"))
    guard = ObstacleAhead(mission.grid, 0.25, 3, 185.0)
    writer = py_trees.blackboard.Client(name="writer")
    writer.register_key("sensors", access=py_trees.common.Access.WRITE)
    from gridbt.hw.interfaces import Pose, SensorFrame, Velocity

    out = []
    for front in readings:
        writer.set("sensors", SensorFrame(0.0, Pose(), Velocity(), False,
                                          (front,) + (0.41,) * 8, 24.0))
        out.append(guard.nearest_m())
    return out


def test_forward_filter_is_a_median_of_five():
    """debounce 3: the median of each sensor's last 5 readings (readings not yet taken
    count as far): a spike is ignored, the third near reading turns it."""
    out = forward_filter([0.41, 0.10, 0.41, 0.41, 0.41, 0.2, 0.2, 0.2])
    assert out == [math.inf, math.inf, 0.41, 0.41, 0.41, 0.41, 0.41, 0.2]


def test_forward_filter_sees_a_noisy_obstacle():
    """Two near readings in three, never three in a row: a run of consecutive near readings
    never comes, the median does."""
    out = forward_filter([0.2, 0.2, 0.41] * 4)
    assert out[-1] == 0.2 and min(out[4:]) == 0.2


def test_the_same_mission_run_twice_gives_the_same_run():
    """Blocked edges, progress and re-plans belong to the run: a second run of the same
    Mission object starts from the mission alone and repeats the first exactly."""
    import dataclasses

    mission = load_mission(mission_path("lab_obstacle_dg"))
    first, ex1 = run_mission(mission)
    second, ex2 = run_mission(mission)
    assert first.to_json() == second.to_json()
    assert first.replans == 1 and first.to_json()["blocked_edges"] == [["D", "G"], ["G", "D"]]
    assert ex1.mtree.routes == ex2.mtree.routes
    assert mission.grid.blocked == []
    with pytest.raises(dataclasses.FrozenInstanceError):
        mission.planner = "greedy"  # type: ignore[misc]
