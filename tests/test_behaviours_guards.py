"""Guards, safe stop and hold still, each ticked alone against fakes."""

from __future__ import annotations

import pytest
from py_trees.common import Status

from gridbt.behaviours.actions import HoldStill, SafeStop
from gridbt.behaviours.context import NAV, OUTCOME
from gridbt.behaviours.guards import AtNode, BatteryLow, CollisionDetected, Paused, QuitRequested


@pytest.fixture
def world(rig):
    return rig.clock, rig.base, rig.ctx, rig.bb, rig.sense


def tick(behaviour) -> Status:
    behaviour.tick_once()
    return behaviour.status


def test_collision_is_a_question_on_the_bumper(world):
    clock, base, ctx, bb, sense = world
    guard = CollisionDetected()
    guard.setup(context=ctx)
    assert guard.name == "Collision?"
    assert tick(guard) == Status.FAILURE
    base.bumper = True
    sense()
    assert tick(guard) == Status.SUCCESS


def test_battery_low_is_debounced(world):
    clock, base, ctx, bb, sense = world
    guard = BatteryLow(22.5, 2.0)
    guard.setup(context=ctx)
    base.battery_v = 22.0
    for t, expect in ((0.0, Status.FAILURE), (1.0, Status.FAILURE), (1.99, Status.FAILURE),
                      (2.0, Status.SUCCESS)):
        clock.t = t
        sense()
        assert tick(guard) == expect, t
    base.battery_v = 23.0
    clock.t = 2.5
    sense()
    assert tick(guard) == Status.FAILURE
    base.battery_v = 22.0  # a new dip starts the debounce again
    clock.t = 3.0
    sense()
    assert tick(guard) == Status.FAILURE


def test_operator_conditions(world):
    clock, base, ctx, bb, sense = world
    quit_, paused = QuitRequested(), Paused()
    for g in (quit_, paused):
        g.setup(context=ctx)
    assert tick(quit_) == Status.FAILURE and tick(paused) == Status.FAILURE
    ctx.operator.toggle()
    assert tick(paused) == Status.SUCCESS
    ctx.operator.toggle()
    assert tick(paused) == Status.FAILURE
    ctx.operator.quit()
    assert tick(quit_) == Status.SUCCESS
    assert ctx.operator.history == ["pause", "resume", "quit"]


def test_safe_stop_zeroes_velocity_and_keeps_the_first_reason(world):
    clock, base, ctx, bb, sense = world
    ctx.command(100.0, 0.0, 5.0)
    first, second = SafeStop("collision"), SafeStop("battery low")
    for b in (first, second):
        b.setup(context=ctx)
    assert tick(first) == Status.SUCCESS
    assert base.last == (0.0, 0.0, 0.0)
    assert tick(second) == Status.SUCCESS
    assert bb.get(OUTCOME).reason == "collision"
    assert [e["event"] for e in ctx.events] == ["guard"]


def test_hold_still_runs_and_commands_zero_every_tick(world):
    clock, base, ctx, bb, sense = world
    hold = HoldStill()
    hold.setup(context=ctx)
    for _ in range(3):
        ctx.command(50.0, 0.0, 0.0)
        assert tick(hold) == Status.RUNNING
        assert base.last == (0.0, 0.0, 0.0)
    hold.stop(Status.INVALID)
    assert [e["event"] for e in ctx.events] == ["paused", "resumed"]


def test_at_goal_needs_the_node_and_no_edge_in_progress(world):
    clock, base, ctx, bb, sense = world
    at = AtNode("I")
    at.setup(context=ctx)
    assert at.name == "At goal I?"
    assert tick(at) == Status.FAILURE
    nav = bb.get(NAV)
    nav.node, nav.edge = "I", ("H", "I")
    assert tick(at) == Status.FAILURE
    nav.edge = None
    assert tick(at) == Status.SUCCESS
