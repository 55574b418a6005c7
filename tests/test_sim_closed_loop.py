"""Closed loop on the simulator: camera frames → detect_line → controllers → base."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from gridbt.hw.sim import SimDriver, make_sim
from gridbt.mission import load_mission
from gridbt.motions import route_motions
from gridbt.planning import plan

MISSION = Path(__file__).resolve().parents[1] / "missions" / "lab_a_to_i.yaml"


def driver(speed: float, compensate: bool = True, *overrides: str) -> SimDriver:
    m = load_mission(MISSION, list(overrides))
    cfg = dataclasses.replace(m.control, speed_mm_s=speed, latency_compensation=compensate)
    return SimDriver(make_sim(m), cfg)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_edge_at_300_with_default_latency(seed):
    d = driver(300.0, True, f"sim.seed={seed}")
    assert d.sim.config.camera.latency_ms == 230.0
    leg = d.follow_edge("A", "D")
    assert leg.ok, leg.reason
    assert leg.rms_mm <= 10.0
    assert leg.max_mm <= 25.0
    assert abs(leg.stop_error_mm) <= 20.0
    assert leg.relocalised > 0                   # the crossing at D corrected odometry
    assert leg.frames == d.observations > 10     # every new frame went through detect_line


def test_edge_recovers_from_a_bad_start():
    d = driver(300.0, True, "sim.start_error=[0, 25, 3]")
    leg = d.follow_edge("A", "D")
    assert leg.ok and abs(leg.stop_error_mm) <= 20.0
    assert abs(leg.end_lateral_mm) < 8.0
    assert max(abs(c) for c in leg.cross_track_mm[-20:]) < 8.0


def test_without_compensation_is_measurably_worse():
    on = driver(300.0, True).follow_edge("A", "D")
    off = driver(300.0, False).follow_edge("A", "D")
    assert on.ok and off.ok
    # the crossing seen 230 ms ago is taken as now: the robot overshoots the node
    assert abs(off.stop_error_mm) > abs(on.stop_error_mm) + 30.0


@pytest.mark.parametrize("start, edge, angle, nxt", [
    ("A", ("A", "D"), -90.0, ("D", "E")),   # right at D, onto D→E
    ("B", ("B", "E"), 90.0, ("E", "D")),    # left at E, onto E→D
    ("B", ("B", "E"), 180.0, ("E", "B")),   # U-turn at E, back onto E→B
])
def test_turn_ends_within_3_degrees(start, edge, angle, nxt):
    d = driver(300.0, True, f"start.node={start}")
    assert d.follow_edge(*edge).ok
    leg = d.turn(angle, next_edge=nxt)
    assert leg.ok, leg.reason
    assert abs(leg.heading_error_deg) <= 3.0
    assert leg.aligned


def test_turn_without_tape_ahead_keeps_odometry_turn():
    d = driver(300.0, True)
    assert d.follow_edge("A", "D").ok
    leg = d.turn(90.0, heading_after=180.0)     # west of D there is no tape
    assert leg.ok and leg.aligned is False
    assert abs(leg.heading_error_deg) <= 3.0


def test_same_seed_same_trace_other_seed_differs():
    a, b, c = (driver(300.0, True, f"sim.seed={s}") for s in (5, 5, 6))
    for d in (a, b, c):
        d.follow_edge("A", "D")
    assert a.trace == b.trace
    assert a.trace != c.trace


def test_lab_route_a_to_i():
    m = load_mission(MISSION)
    result = plan(m, "dijkstra")
    motions = route_motions(m.grid, result.route, m.start.heading, m.goal.heading).items
    assert [x.kind for x in motions] == ["S", "S", "R", "S", "S"]
    d = SimDriver(make_sim(m), dataclasses.replace(m.control, speed_mm_s=300.0))
    legs = d.run_motions(motions)
    assert all(leg.ok for leg in legs)
    edges = [leg for leg in legs if leg.kind == "edge"]
    assert max(leg.max_mm for leg in edges) <= 25.0
    assert all(abs(leg.stop_error_mm) <= 20.0 for leg in edges)
    end = d.sim.true_pose()
    ix, iy = d.sim.node_position("I")
    assert abs(end.x - ix) < 20.0 and abs(end.y - iy) < 20.0


def test_pause_and_resume_mid_edge():
    d = driver(300.0, True)
    leg = d.follow_edge("A", "D", pause_at_mm=400.0, pause_s=3.0)
    assert leg.ok, leg.reason
    assert leg.duration_s > 3.0 + 3.5
    assert abs(leg.stop_error_mm) <= 20.0 and leg.max_mm <= 25.0
    # it really stood still during the pause
    still = [row for row in d.trace if row[7] == row[8] == row[9] == 0.0]
    assert len(still) >= 3.0 / d.tick_s - 2
