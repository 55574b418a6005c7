"""Guards, safe stop and hold still, each ticked alone against fakes."""

from __future__ import annotations

import numpy as np
import pytest
from py_trees.common import Status

from gridbt.bt.actions import HoldStill, SafeStop
from gridbt.bt.context import NAV, OUTCOME
from gridbt.bt.guards import AtNode, BatteryLow, CollisionDetected, Paused, QuitRequested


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


def battery_trip_time(world, volts, dt=0.05):
    """Feed the guard one reading per tick (t = i·dt); the first time it trips, or None."""
    clock, base, ctx, bb, sense = world
    guard = BatteryLow(22.5, 2.0)
    guard.setup(context=ctx)
    for i, v in enumerate(volts):
        clock.t = i * dt
        base.battery_v = v
        sense()
        if tick(guard) == Status.SUCCESS:
            return clock.t
    return None


def test_battery_low_from_the_start_is_refused_at_once(world):
    # low at the first reading: the mission is refused before anything moves (#23.6);
    # a battery that drops later is debounced (below)
    assert battery_trip_time(world, [22.0] * 100) == 0.0


def test_battery_low_trips_two_seconds_after_a_clean_drop(world):
    t = battery_trip_time(world, [24.0] * 100 + [21.0] * 100)  # drop at 5 s
    assert t == pytest.approx(7.0, abs=0.06)


def test_a_short_dip_does_not_trip_the_battery_guard(world):
    # 1.5 s low in a 4 s window: the median stays high
    assert battery_trip_time(world, [24.0] * 100 + [21.0] * 30 + [24.0] * 100) is None


def test_a_noisy_battery_below_the_threshold_trips(world):
    """22.40 V mean with 0.1 V of noise: 84 % of the readings are low but runs of 2 s of
    consecutive low readings never happen; the median over the window is low."""
    rng = np.random.default_rng(3)
    volts = 22.40 + 0.1 * rng.standard_normal(400)
    assert (volts < 22.5).mean() > 0.8
    run = longest = 0
    for v in volts:
        run = run + 1 if v < 22.5 else 0
        longest = max(longest, run)
    assert longest * 0.05 < 2.0  # the old rule (2 s of consecutive low readings) never trips
    t = battery_trip_time(world, volts)
    assert t is not None and t <= 2.1


def test_a_noisy_battery_above_the_threshold_does_not_trip(world):
    rng = np.random.default_rng(4)
    assert battery_trip_time(world, 22.65 + 0.1 * rng.standard_normal(400)) is None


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
