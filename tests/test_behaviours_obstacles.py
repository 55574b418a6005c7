"""Obstacle ahead? and Avoid obstacle ticked alone against fakes and a fake clock."""

from __future__ import annotations

import py_trees
import pytest
from py_trees.common import Access, Status

from gridbt.behaviours.context import (
    MOTIONS,
    NAV,
    OBSTACLE,
    OUTCOME,
    PLAN,
    SENSORS,
    NavState,
    Operator,
    Outcome,
    RobotContext,
)
from gridbt.behaviours.obstacles import AvoidObstacle, ObstacleAhead, ReplanConfig
from gridbt.hw.interfaces import Pose
from gridbt.mission import load_mission
from gridbt.tree import planner_for
from tests.fakes import FakeCamera, FakeClock, KinematicBase


@pytest.fixture
def rig():
    py_trees.blackboard.Blackboard.clear()
    mission = load_mission("missions/lab_a_to_i.yaml")
    clock = FakeClock()
    base = KinematicBase(clock, pose=Pose(0.0, 1400.0, 90.0))
    ctx = RobotContext(base=base, camera=FakeCamera(clock), clock=clock, operator=Operator())
    bb = py_trees.blackboard.Client(name="rig")
    for key in (SENSORS, NAV, OUTCOME, PLAN, MOTIONS, OBSTACLE):
        bb.register_key(key, access=Access.WRITE)
    nav = NavState("D", 90.0, edge=("D", "G"), edge_travelled_mm=400.0, last_node="D")
    bb.set(NAV, nav)
    bb.set(OUTCOME, Outcome())
    bb.set(OBSTACLE, None)
    bb.set(PLAN, None)
    bb.set(MOTIONS, [])
    installed: list[list[str]] = []
    guard = ObstacleAhead(mission.grid, 0.25, 3, 185.0)
    avoid = AvoidObstacle(mission.grid, planner_for(mission),
                          lambda m, r: installed.append(r), lambda: len(installed),
                          ReplanConfig(max=2), 5.0, 0.25, 12.0)
    for b in (guard, avoid):
        b.setup(context=ctx)
    yield mission, clock, base, ctx, bb, guard, avoid, installed
    py_trees.blackboard.Blackboard.clear()


def sense(rig, front_m: float) -> None:
    mission, clock, base, ctx, bb, *_ = rig
    base.distances_m = (front_m,) + (0.41,) * 8
    bb.set(SENSORS, base.read())


def tick(b) -> Status:
    b.tick_once()
    return b.status


def test_guard_trips_after_the_debounce_and_latches(rig):
    mission, clock, base, ctx, bb, guard, avoid, installed = rig
    results = []
    for _ in range(4):
        sense(rig, 0.12)
        results.append(tick(guard))
    assert results == [Status.FAILURE, Status.FAILURE, Status.SUCCESS, Status.SUCCESS]
    state = bb.get(OBSTACLE)
    assert state.edge == ("D", "G") and state.source == "ir"
    sense(rig, 0.41)  # out of range: still handled until the handler clears the latch
    assert tick(guard) == Status.SUCCESS


def test_guard_ignores_what_lies_beyond_the_edge_and_nodes(rig):
    mission, clock, base, ctx, bb, guard, avoid, installed = rig
    nav = bb.get(NAV)
    nav.edge_travelled_mm = 900.0  # 100 mm to G: 0.2 m + 185 mm ahead is past G
    for _ in range(5):
        sense(rig, 0.20)
        assert tick(guard) == Status.FAILURE
    nav.edge = None  # turning on a node: nothing is "on the edge"
    for _ in range(5):
        sense(rig, 0.10)
        assert tick(guard) == Status.FAILURE


def test_obstacle_that_clears_in_time_releases_the_route(rig):
    mission, clock, base, ctx, bb, guard, avoid, installed = rig
    for _ in range(3):
        sense(rig, 0.12)
        tick(guard)
    ctx.command(200.0, 0.0, 0.0)
    for _ in range(20):  # 2 s of waiting
        sense(rig, 0.12)
        assert tick(avoid) == Status.RUNNING
        assert base.last == (0.0, 0.0, 0.0)
        base.advance(0.1)
    sense(rig, 0.41)
    assert tick(avoid) == Status.FAILURE
    assert bb.get(OBSTACLE) is None and installed == [] and mission.grid.blocked == []


def test_obstacle_that_stays_blocks_backs_off_and_replans(rig):
    mission, clock, base, ctx, bb, guard, avoid, installed = rig
    for _ in range(3):
        sense(rig, 0.12)
        tick(guard)
    statuses = []
    while clock.t < 20.0 and not installed:
        sense(rig, 0.12 if base.pose.y > 1300 else 0.41)
        statuses.append(tick(avoid))
        base.advance(0.05)
    assert installed, "re-planned"
    assert set(statuses) == {Status.RUNNING}
    assert mission.grid.blocked == [("D", "G"), ("G", "D")]
    assert 5.0 <= clock.t <= 12.0
    assert base.pose.y == pytest.approx(1000.0, abs=20.0)  # backed 400 mm to D
    nav = bb.get(NAV)
    assert nav.node == "D" and nav.edge is None
    assert installed[0][0] == "D" and "G" not in installed[0][:2]
    assert bb.get(OBSTACLE) is None


def test_no_route_left_ends_the_mission(rig):
    mission, clock, base, ctx, bb, guard, avoid, installed = rig
    for a, b in (("D", "E"), ("D", "A")):
        mission.grid.block(a, b)
    for _ in range(3):
        sense(rig, 0.12)
        tick(guard)
    status = Status.RUNNING
    while clock.t < 20.0 and status == Status.RUNNING:
        sense(rig, 0.12)
        status = tick(avoid)
        base.advance(0.05)
    assert status == Status.SUCCESS  # handled: the mission ends
    outcome = bb.get(OUTCOME)
    assert outcome.reason == "no route" and "D→G" in outcome.detail
    assert base.last == (0.0, 0.0, 0.0) and installed == []
