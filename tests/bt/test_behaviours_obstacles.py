"""Obstacle ahead? and the Avoid obstacle subtree ticked against fakes and a fake clock."""

from __future__ import annotations

import pytest
from py_trees.common import Status

from gridbt.bt.context import BLOCKED, NAV, OBSTACLE, OUTCOME, REPLANS, NavState
from gridbt.bt.guard_config import GuardsConfig, ReplanConfig
from gridbt.bt.obstacles import (
    BackOff,
    BlockEdge,
    LatchObstacle,
    ObstacleAhead,
    Replan,
    WaitForClear,
    avoid_obstacle,
)
from gridbt.hw.interfaces import Pose
from gridbt.mission.legs import route_planner
from gridbt.mission.loading import load_mission
from gridbt.testing import FakeBase, VirtualClock
from tests.conftest import LAB


@pytest.fixture
def obstacle_rig(rig_factory):
    mission = load_mission(LAB)
    nav = NavState("D", 90.0, edge=("D", "G"), edge_travelled_mm=400.0, last_node="D")
    rig = rig_factory(base=FakeBase(VirtualClock(), pose=Pose(0.0, 1400.0, 90.0),
                                    kinematic=True), nav=nav)
    installed: list[list[str]] = []
    guard = ObstacleAhead(mission.grid, 0.25, 3, 185.0)
    avoid = avoid_obstacle(mission.grid, route_planner(mission),
                           lambda m, r: installed.append(r), GuardsConfig(),
                           ReplanConfig(max=2), 12.0)
    rig.setup(guard, avoid)
    return mission, rig, guard, avoid, installed


def sense(rig, front_m: float) -> None:
    rig.base.distances_m = (front_m,) + (0.41,) * 8
    rig.sense()


def tick(b) -> Status:
    b.tick_once()
    return b.status


def trip(mission, rig, guard, avoid) -> None:
    """Three near readings trip the guard; the first leaf of the subtree latches."""
    for _ in range(3):
        sense(rig, 0.12)
        tick(guard)
    assert guard.status == Status.SUCCESS
    tick(avoid)


def test_guard_trips_after_the_debounce_and_stays_true_while_latched(obstacle_rig):
    mission, rig, guard, avoid, installed = obstacle_rig
    results = []
    for _ in range(3):
        sense(rig, 0.12)
        results.append(tick(guard))
    assert results == [Status.FAILURE, Status.FAILURE, Status.SUCCESS]
    assert rig.bb.get(OBSTACLE) is None            # the condition only reads
    assert tick(avoid) == Status.RUNNING            # Latch obstacle, then Wait…
    state = rig.bb.get(OBSTACLE)
    assert state.edge == ("D", "G") and state.source == "ir"
    assert avoid.children[0].name == "Latch obstacle"
    assert [e["event"] for e in rig.ctx.events] == ["obstacle"]
    sense(rig, 0.41)  # out of range: still handled until the subtree clears the latch
    assert tick(guard) == Status.SUCCESS


def test_guard_ignores_what_lies_beyond_the_edge_and_nodes(obstacle_rig):
    mission, rig, guard, avoid, installed = obstacle_rig
    nav = rig.bb.get(NAV)
    nav.edge_travelled_mm = 900.0  # 100 mm to G: 0.2 m + 185 mm ahead is past G
    for _ in range(5):
        sense(rig, 0.20)
        assert tick(guard) == Status.FAILURE
    nav.edge = None  # turning on a node: nothing is "on the edge"
    for _ in range(5):
        sense(rig, 0.10)
        assert tick(guard) == Status.FAILURE


def test_subtree_names_each_phase():
    mission = load_mission(LAB)
    ir = avoid_obstacle(mission.grid, route_planner(mission), lambda m, r: None,
                        GuardsConfig(), ReplanConfig(), 3.0)
    assert [c.name for c in ir.children] == [
        "Latch obstacle", "Wait for the way to clear", "Block edge", "Back off to the node",
        "Re-plan or stop"]
    assert [c.name for c in ir.children[-1].children] == ["Re-plan", "Safe stop (no route)"]
    assert [type(c) for c in ir.children[:4]] == [LatchObstacle, WaitForClear, BlockEdge,
                                                   BackOff]
    assert isinstance(ir.children[-1].children[0], Replan)
    bump = avoid_obstacle(mission.grid, route_planner(mission), lambda m, r: None,
                          GuardsConfig(), ReplanConfig(), 3.0, source="bumper")
    assert [c.name for c in bump.children] == [
        "Latch contact", "Block edge", "Back off to the node", "Re-plan or stop"]


def test_obstacle_that_clears_in_time_releases_the_route(obstacle_rig):
    mission, rig, guard, avoid, installed = obstacle_rig
    trip(mission, rig, guard, avoid)
    rig.ctx.command(200.0, 0.0, 0.0)
    for _ in range(20):  # 2 s of waiting
        sense(rig, 0.12)
        assert tick(avoid) == Status.RUNNING
        assert avoid.current_child.name == "Wait for the way to clear"
        assert rig.base.last == (0.0, 0.0, 0.0)
        rig.base.advance(0.1)
    sense(rig, 0.41)
    assert tick(avoid) == Status.FAILURE
    assert rig.bb.get(OBSTACLE) is None and installed == []
    assert rig.bb.get(BLOCKED) == frozenset()
    assert mission.grid.with_blocked(()).blocked == []


def test_obstacle_that_stays_blocks_backs_off_and_replans(obstacle_rig):
    mission, rig, guard, avoid, installed = obstacle_rig
    trip(mission, rig, guard, avoid)
    statuses, phases = [], []
    while rig.clock.t < 20.0 and not installed:
        sense(rig, 0.12 if rig.base.pose.y > 1300 else 0.41)
        statuses.append(tick(avoid))
        phases.append(avoid.tip().name)
        rig.base.advance(0.05)
    assert installed, "re-planned"
    assert set(statuses) == {Status.RUNNING}
    assert list(dict.fromkeys(phases)) == ["Wait for the way to clear", "Back off to the node",
                                           "Re-plan"]
    assert rig.bb.get(BLOCKED) == {("D", "G"), ("G", "D")}
    assert mission.grid.blocked == []          # the mission's grid is never changed
    assert 5.0 <= rig.clock.t <= 12.0
    assert rig.base.pose.y == pytest.approx(1000.0, abs=20.0)  # backed 400 mm to D
    nav = rig.bb.get(NAV)
    assert nav.node == "D" and nav.edge is None
    assert installed[0][0] == "D" and "G" not in installed[0][:2]
    assert rig.bb.get(OBSTACLE) is None and rig.bb.get(REPLANS) == 1


def test_a_pause_during_the_back_off_resumes_it(obstacle_rig):
    mission, rig, guard, avoid, installed = obstacle_rig
    trip(mission, rig, guard, avoid)
    while rig.clock.t < 20.0 and avoid.tip().name != "Back off to the node":
        sense(rig, 0.12)
        tick(avoid)
        rig.base.advance(0.05)
    for _ in range(4):
        sense(rig, 0.41)
        tick(avoid)
        rig.base.advance(0.05)
    avoid.stop(Status.INVALID)              # what a pause above it does
    assert rig.base.last == (0.0, 0.0, 0.0)
    y_paused = rig.base.pose.y
    assert 1000.0 < y_paused < 1400.0
    sense(rig, 0.41)
    assert tick(avoid) == Status.RUNNING    # straight back into the back-off: no new wait
    assert avoid.tip().name == "Back off to the node"
    while rig.clock.t < 30.0 and not installed:
        sense(rig, 0.41)
        tick(avoid)
        rig.base.advance(0.05)
    assert rig.base.pose.y == pytest.approx(1000.0, abs=20.0)
    assert rig.bb.get(REPLANS) == 1


def tick_until_done(rig, avoid):
    """Tick the avoidance branch with the path clear ahead (0.12 V) until it ends or 20 s."""
    status = Status.RUNNING
    while rig.clock.t < 20.0 and status == Status.RUNNING:
        sense(rig, 0.12)
        status = tick(avoid)
        rig.base.advance(0.05)
    return status


def test_no_route_left_ends_the_mission(obstacle_rig):
    mission, rig, guard, avoid, installed = obstacle_rig
    rig.bb.set(BLOCKED, frozenset({("D", "E"), ("E", "D"), ("D", "A"), ("A", "D")}))
    trip(mission, rig, guard, avoid)
    status = tick_until_done(rig, avoid)
    assert status == Status.SUCCESS  # handled by "Safe stop (no route)": the mission ends
    outcome = rig.bb.get(OUTCOME)
    assert outcome.reason == "no route" and "D→G" in outcome.detail
    assert rig.base.last == (0.0, 0.0, 0.0) and installed == []


def test_the_replan_limit_ends_the_mission(obstacle_rig):
    mission, rig, guard, avoid, installed = obstacle_rig
    rig.bb.set(REPLANS, 2)
    trip(mission, rig, guard, avoid)
    status = tick_until_done(rig, avoid)
    assert status == Status.SUCCESS
    assert "re-plan limit of 2" in rig.bb.get(OUTCOME).detail and installed == []


# ----- the robot's own bump hold (#23.8: REC's daemon ignores motion 1 s after a bump) ---
def test_a_bumper_back_off_waits_out_the_robots_bump_hold(rig_factory):
    """After a contact the back-off commands nothing for `bump_hold_s` (the robot would
    ignore it), then backs off; the robot here is one that does ignore it."""
    mission = load_mission(LAB)
    nav = NavState("D", 90.0, edge=("D", "G"), edge_travelled_mm=400.0, last_node="D")
    rig = rig_factory(base=FakeBase(VirtualClock(), pose=Pose(0.0, 1400.0, 90.0),
                                    kinematic=True, bumper=True), nav=nav)
    installed: list[list[str]] = []
    avoid = avoid_obstacle(mission.grid, route_planner(mission),
                           lambda m, r: installed.append(r), GuardsConfig(bump_hold_s=1.0),
                           ReplanConfig(max=2), 12.0, source="bumper")
    rig.setup(avoid)
    first_move = None
    while rig.clock.t < 20.0 and not installed:
        rig.base.bumper = rig.clock.t < 0.3          # pressed at first, released soon
        rig.sense()
        tick(avoid)
        if first_move is None and rig.base.last is not None and rig.base.last[0] < 0:
            first_move = rig.clock.t
        rig.base.advance(0.05)
    assert installed, "backed off and re-planned"
    assert first_move is not None and 1.0 <= first_move <= 1.1
    assert rig.base.pose.y == pytest.approx(1000.0, abs=20.0)


def test_the_stall_guard_does_not_count_the_bump_hold(rig_factory):
    """Commanded to move, the odometry still: a stall after `stall_s` (0.5 s here), but
    not while the robot's own bump hold (1 s from the bump) lasts."""
    from gridbt.bt.guards import RobotFault

    rig = rig_factory(base=FakeBase(VirtualClock()))
    fault = RobotFault(0.5, bump_hold_s=1.0)
    rig.setup(fault)
    rig.sense()
    assert tick(fault) == Status.FAILURE          # first tick: no bumper, no stall
    rig.ctx.command(-120.0, 0.0, 0.0)             # backing off, the robot stands still
    rig.clock.advance(0.1)
    rig.base.bumper = True                        # the bump
    times = []
    while rig.clock.t < 3.0:
        rig.sense()
        rig.ctx.command(-120.0, 0.0, 0.0)
        if tick(fault) == Status.SUCCESS:
            times.append(rig.clock.t)
            break
        rig.base.bumper = rig.clock.t < 0.4
        rig.clock.advance(0.05)
    # the hold ends 1.1 s in; the stall counts from there: 0.5 s on, at 1.6 s and later
    assert times and 1.6 <= times[0] <= 1.75, times
    assert fault.reason.startswith("stalled: the odometry stopped counting")
