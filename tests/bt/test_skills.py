"""FollowLine, Turn and PlanRoute ticked alone against fakes and a fake clock."""

from __future__ import annotations

import pytest
from py_trees.common import Status

from gridbt.bt.context import BLOCKED, FRAME, LINE, MOTIONS, NAV, OUTCOME, PLAN, SENSORS
from gridbt.bt.guard_config import GuardsConfig
from gridbt.bt.route import PlanRoute
from gridbt.bt.skills.follow_line import FollowLine
from gridbt.bt.skills.turn import Turn
from gridbt.control.config import ControlConfig
from gridbt.hw.interfaces import Pose
from gridbt.mission.legs import route_planner
from gridbt.mission.loading import load_mission
from gridbt.perception.camera import load_default
from gridbt.testing import FakeBase, TapeCamera, VirtualClock
from tests.conftest import LAB

# Tape from A (0, 0) north to D (0, 1000) and on to G, plus the crossing D→E.
TAPE = [[[0, -300], [0, 2000]], [[-300, 1000], [1300, 1000]]]


@pytest.fixture
def rig(rig_factory):
    base = FakeBase(VirtualClock(), pose=Pose(0.0, 0.0, 90.0), kinematic=True)
    model = load_default()
    r = rig_factory(base=base, camera=TapeCamera(base, model, TAPE), camera_model=model)
    return r.clock, r.base, r.camera, r.ctx, r.bb


def drive(behaviour, rig, max_s: float, dt: float = 0.05, until=None) -> Status:
    clock, base, camera, ctx, bb = rig
    t_end = clock.t + max_s
    while clock.t < t_end:
        bb.set(SENSORS, base.read())
        bb.set(FRAME, camera.grab())
        behaviour.tick_once()
        if behaviour.status != Status.RUNNING or (until and until()):
            return behaviour.status
        base.advance(dt)
    return behaviour.status


def follow(rig, **kw) -> FollowLine:
    clock, base, camera, ctx, bb = rig
    skill = FollowLine(0, ("A", "D"), 1000.0, ControlConfig(), GuardsConfig(**kw))
    skill.setup(context=ctx)
    return skill


def test_follow_line_drives_the_edge_and_stops_at_the_node(rig):
    clock, base, camera, ctx, bb = rig
    skill = follow(rig)
    assert skill.name == "Follow line A→D"
    assert drive(skill, rig, 20.0) == Status.SUCCESS
    assert base.pose.y == pytest.approx(1000.0, abs=20.0)
    assert abs(base.pose.x) < 10.0
    assert base.last == (0.0, 0.0, 0.0)
    nav = bb.get(NAV)
    assert nav.node == "D" and nav.edge is None and 0 in nav.done
    assert max(c[1] for c in base.commands) == pytest.approx(ControlConfig().speed_mm_s, abs=1.0)
    obs = bb.get(LINE)  # what the skill acted on is on the blackboard, typed
    assert obs is not None and obs.stamp is not None and not obs.lost


def test_follow_line_lost_sweeps_then_fails_with_line_lost(rig):
    clock, base, camera, ctx, bb = rig
    camera.covered = True
    skill = follow(rig, line_lost_s=0.5, recovery_s=2.0)
    status = drive(skill, rig, 10.0)
    assert status == Status.FAILURE
    assert bb.get(OUTCOME).reason == "line lost"
    assert clock.t == pytest.approx(2.5, abs=0.11)
    sweep = [c for c in base.commands if 0.6 < c[0] < 2.4]
    assert sweep and all(c[1] == 0.0 and c[3] != 0.0 for c in sweep)
    assert {c[3] > 0 for c in sweep} == {True, False}  # it sweeps both ways
    assert base.last == (0.0, 0.0, 0.0)


def test_follow_line_reacquires_during_the_sweep(rig):
    clock, base, camera, ctx, bb = rig
    camera.covered = True
    skill = follow(rig, line_lost_s=0.5, recovery_s=5.0)
    drive(skill, rig, 1.5)
    assert skill.status == Status.RUNNING
    camera.covered = False
    assert drive(skill, rig, 20.0) == Status.SUCCESS
    assert bb.get(NAV).node == "D"


def test_interrupted_follow_line_resumes_with_what_remains(rig):
    clock, base, camera, ctx, bb = rig
    skill = follow(rig)
    drive(skill, rig, 20.0, until=lambda: base.pose.y > 400)
    skill.stop(Status.INVALID)  # what a pause does to the running route
    assert base.last == (0.0, 0.0, 0.0)
    travelled = bb.get(NAV).edge_travelled_mm
    assert 380 < travelled < 450
    base.advance(5.0)  # standing still
    assert drive(skill, rig, 20.0) == Status.SUCCESS
    assert base.pose.y == pytest.approx(1000.0, abs=20.0)
    events = [e["event"] for e in ctx.events]
    assert "edge resumed" in events


def test_done_motion_succeeds_at_once_without_moving(rig):
    clock, base, camera, ctx, bb = rig
    bb.get(NAV).done.add(0)
    skill = follow(rig)
    bb.set(SENSORS, base.read())
    skill.tick_once()
    assert skill.status == Status.SUCCESS and base.commands == []


def test_turn_right_ends_within_three_degrees(rig):
    clock, base, camera, ctx, bb = rig
    base.pose = Pose(0.0, 1000.0, 90.0)  # at D facing north; tape D→E runs east
    turn = Turn(1, "R", "D", 0.0, ControlConfig())
    turn.setup(context=ctx)
    assert drive(turn, rig, 10.0) == Status.SUCCESS
    assert base.pose.phi_deg == pytest.approx(0.0, abs=3.0)
    assert bb.get(NAV).heading == 0.0 and 1 in bb.get(NAV).done
    assert base.last == (0.0, 0.0, 0.0)


def test_plan_route_writes_the_plan_and_installs_the_route(rig):
    clock, base, camera, ctx, bb = rig
    mission = load_mission(LAB)
    installed = []
    plan = PlanRoute(route_planner(mission), lambda motions, route: installed.append(route))
    plan.setup(context=ctx)
    plan.tick_once()
    assert plan.status == Status.SUCCESS
    assert bb.get(PLAN).route == ["A", "D", "G", "H", "I"]
    assert [m.kind for m in bb.get(MOTIONS)] == ["S", "S", "R", "S", "S"]
    assert installed == [["A", "D", "G", "H", "I"]]


def test_plan_route_fails_with_no_route_when_blocked(rig):
    clock, base, camera, ctx, bb = rig
    mission = load_mission(LAB)
    bb.set(BLOCKED, frozenset({("A", "B"), ("A", "D")}))
    plan = PlanRoute(route_planner(mission), lambda motions, route: None)
    plan.setup(context=ctx)
    plan.tick_once()
    assert plan.status == Status.FAILURE
    assert bb.get(OUTCOME).reason == "no route"
