"""The mission tree on the simulator: every planner, every fault, pause/resume, quit."""

from __future__ import annotations

import json
import math

import py_trees
import pytest

from gridbt.app.runner import RunOptions, run_mission
from gridbt.bt.skills.follow_line import FollowLine
from gridbt.executive.loop import OperatorScript
from gridbt.mission.loading import load_mission
from tests.conftest import mission_path

LAB = mission_path("lab_a_to_i")


def run(tmp_path, overrides=(), script=None, **kw):
    py_trees.blackboard.Blackboard.clear()
    mission = load_mission(LAB, list(overrides))
    trace = tmp_path / "trace.jsonl"
    options = RunOptions(trace=str(trace), observers=[OperatorScript(script)] if script else [],
                         **kw)
    summary, ex = run_mission(mission, options)
    records = [json.loads(line) for line in trace.read_text().splitlines()]
    return summary, ex, records


def assert_stopped_cleanly(summary, records, reason):
    assert summary.status == "FAILURE"
    assert summary.reason == reason
    last = records[-1]
    assert last["status"] == "FAILURE" and last["reason"] == reason
    assert last["setpoint"] == [0.0, 0.0, 0.0]
    assert len(records) == summary.ticks  # one record per tick: the trace is complete


@pytest.mark.parametrize("planner,route", [
    ("greedy", ["A", "B", "E", "F", "I"]),
    ("dijkstra", ["A", "D", "G", "H", "I"]),
    ("bfs", None), ("dfs", None), ("astar", None), ("fastest", None),
])
def test_lab_mission_reaches_i_with_every_planner(tmp_path, planner, route):
    summary, ex, records = run(tmp_path, [f"planner={planner}"])
    assert summary.status == "SUCCESS", summary.reason
    assert summary.final_node == "I"
    if route:
        assert summary.route == route
    assert summary.cross_track_rms_mm is not None and summary.cross_track_rms_mm <= 10
    truth = ex.ground_truth.path[-1]
    assert math.dist(truth, (2000.0, 2000.0)) <= 40.0


def test_lab_mission_meets_the_time_and_accuracy_goals(tmp_path):
    summary, ex, records = run(tmp_path)
    assert summary.status == "SUCCESS"
    assert summary.time_s <= 30.0
    assert summary.cross_track_rms_mm <= 10.0
    assert summary.motions == ["S", "S", "R", "S", "S"]
    assert summary.replans == 0
    assert records[-1]["status"] == "SUCCESS"
    assert records[-1]["setpoint"] == [0.0, 0.0, 0.0]


def test_bumper_hit_mid_edge_fails_with_collision(tmp_path):
    # A box appears over the robot's body while it drives A→D (y 0..1200 covers it).
    box = "{shape: box, center_mm: [0, 600], size_mm: [500, 1200], appear_s: 1.0}"
    summary, ex, records = run(tmp_path, [f"sim.obstacles=[{box}]"])
    assert_stopped_cleanly(summary, records, "collision")
    trip = next(r for r in records if any(e.get("reason") == "collision"
                                          for e in r.get("events", [])))
    assert trip["sensors"]["bumper"] is True
    assert trip["setpoint"] == [0.0, 0.0, 0.0]  # zero velocity in the tick the guard fired
    assert 1.0 <= trip["t"] <= 1.2


def test_battery_drained_below_the_limit_fails_with_battery_low(tmp_path):
    summary, ex, records = run(tmp_path, ["sim.battery.drop_at_s=5", "sim.battery.drop_to_v=21"])
    assert_stopped_cleanly(summary, records, "battery low")
    # debounced: the guard fires 2 s after the drop, not at the first low reading
    assert 7.0 <= summary.time_s <= 7.3


def test_camera_covered_recovers_then_fails_with_line_lost(tmp_path):
    summary, ex, records = run(tmp_path, ["sim.faults.camera_covered=[[4, 100]]"])
    assert_stopped_cleanly(summary, records, "line lost")
    events = [e["event"] for r in records for e in r.get("events", [])]
    assert "line lost" in events and "recovery sweep" in events
    assert events.index("line lost") < events.index("recovery sweep")
    sweep = [r for r in records if r["setpoint"][2] != 0 and r["setpoint"][0] == 0]
    assert sweep, "the recovery sweep turns in place"


def test_pause_mid_edge_then_resume_finishes_and_holds_still(tmp_path):
    summary, ex, records = run(tmp_path, script=[(3.0, "pause"), (13.0, "resume")])
    assert summary.status == "SUCCESS", summary.reason
    assert summary.final_node == "I"
    still = [r for r in records if 3.6 <= r["t"] <= 13.0]
    assert still and all(r["setpoint"] == [0.0, 0.0, 0.0] for r in still)
    xs = [r["truth"] for r in still]
    moved = max(math.dist(xs[0], p) for p in xs)
    assert moved < 1.0, f"moved {moved:.2f} mm while paused"
    events = [e["event"] for r in records for e in r.get("events", [])]
    assert "paused" in events and "resumed" in events and "edge resumed" in events
    assert summary.time_s >= 10.0 + 10.0  # the pause added its 10 s to a ~11 s mission


def test_quit_ends_with_quit(tmp_path):
    summary, ex, records = run(tmp_path, script=[(2.0, "quit")])
    assert_stopped_cleanly(summary, records, "quit")
    assert summary.time_s == pytest.approx(2.05, abs=0.06)


def test_exception_inside_a_skill_stops_and_fails_with_the_error_in_the_trace(tmp_path,
                                                                              monkeypatch):
    original = FollowLine.step

    def broken(self):
        if self.context.clock.now() > 2.0:
            raise ZeroDivisionError("controller blew up")
        return original(self)

    monkeypatch.setattr(FollowLine, "step", broken)
    summary, ex, records = run(tmp_path)
    assert summary.status == "FAILURE"
    assert "controller blew up" in summary.reason
    assert records[-1]["setpoint"] == [0.0, 0.0, 0.0]
    assert "ZeroDivisionError" in records[-1]["error"]


def test_unreachable_goal_fails_with_no_route(tmp_path):
    summary, ex, records = run(tmp_path, ["goal.node=I",
                                          "grid={nodes: {A: [0,0], D: [0,1000], I: [2000, 2000]},"
                                          " edges: [[A, D, 1]]}"])
    assert_stopped_cleanly(summary, records, "no route")


def test_same_seed_same_trace_other_seed_other_noise(tmp_path):
    def trace_of(seed: int) -> str:
        path = tmp_path / f"t{seed}.jsonl"
        py_trees.blackboard.Blackboard.clear()
        mission = load_mission(LAB, [f"sim.seed={seed}"])
        run_mission(mission, RunOptions(trace=str(path)))
        return path.read_text()

    first, again, other = trace_of(7), trace_of(7), trace_of(8)
    assert first == again
    assert first != other


def test_quit_while_paused_ends_with_quit(tmp_path):
    summary, ex, records = run(tmp_path, script=[(2.0, "pause"), (4.0, "quit")])
    assert_stopped_cleanly(summary, records, "quit")
    assert 4.0 <= summary.time_s <= 4.2
