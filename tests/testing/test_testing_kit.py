"""gridbt.testing: the fakes, the wired context, the ticker and the installed pytest plugin."""

from __future__ import annotations

import importlib.metadata

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from gridbt.bt.context import BLOCKED, FRAME, LINE, NAV, REPLANS, SENSORS
from gridbt.bt.guards import BatteryLow, CollisionDetected
from gridbt.hw.interfaces import Base, Camera, Clock, DigitalOutputs, Pose
from gridbt.perception.observation import LineObservation
from gridbt.testing import (
    FakeBase,
    FakeCamera,
    VirtualClock,
    blackboard_client,
    reset_blackboard,
    robot_context,
    sense,
    tick,
    tick_until,
)


def test_the_fakes_are_what_the_executive_expects():
    clock = VirtualClock()
    base, camera = FakeBase(clock), FakeCamera(clock)
    assert isinstance(clock, Clock) and isinstance(base, Base) and isinstance(camera, Camera)
    assert isinstance(base, DigitalOutputs)


def test_fake_base_records_set_points_and_plays_its_script():
    clock = VirtualClock()
    base = FakeBase(clock).at(1.0, bumper=True, front_m=0.1).at(2.0, battery_v=21.0)
    base.set_velocity(100.0, 0.0, 5.0)
    first = base.read()
    assert not first.bumper and first.distances_m == (0.41,) * 9 and first.battery_v == 24.0
    clock.advance(1.0)
    hit = base.read()
    assert hit.bumper and [hit.distances_m[i] for i in (8, 0, 1)] == [0.1] * 3
    assert hit.battery_v == 24.0 and hit.stamp == 1.0
    clock.advance(1.0)
    assert base.read().battery_v == 21.0
    base.stop()
    assert base.commands == [(0.0, 100.0, 0.0, 5.0), (2.0, 0.0, 0.0, 0.0)] and base.stopped
    with pytest.raises(TypeError, match="unknown sensor"):
        base.at(3.0, lidar=1)


def test_a_kinematic_base_drives_by_its_set_point():
    base = FakeBase(kinematic=True, pose=Pose(0.0, 0.0, 90.0))
    base.set_velocity(200.0, 0.0, 0.0)
    base.advance(2.0)
    assert base.pose.y == pytest.approx(400.0) and abs(base.pose.x) < 1e-9
    assert base.clock.now() == 2.0


def test_fake_camera_scripts_frames_and_line_observations():
    clock = VirtualClock()
    images = [np.full((120, 160, 3), i, np.uint8) for i in (1, 2)]
    obs = LineObservation(((80.0, 35.0), (80.0, 55.0)), ((540.0, 0.0), (390.0, 0.0)), 0.0,
                          0.0, False, None, 1.0, False, None)
    camera = FakeCamera(clock, images=images, observations=[None, obs])
    ctx = robot_context(camera=camera, clock=clock)
    bb = blackboard_client()
    sense(ctx)
    assert bb.get(FRAME).seq == 1 and bb.get(FRAME).image[0, 0, 0] == 1 and bb.get(LINE) is None
    sense(ctx)
    assert bb.get(FRAME).image[0, 0, 0] == 2 and bb.get(LINE) is obs
    sense(ctx)                                   # the last frame and observation repeat
    assert bb.get(FRAME).seq == 3 and bb.get(FRAME).image[0, 0, 0] == 2
    assert bb.get(SENSORS).stamp == 0.0


def test_robot_context_starts_the_blackboard_like_a_run():
    ctx = robot_context()
    bb = blackboard_client()
    bb.set(REPLANS, 3)
    ctx = robot_context()
    assert bb.get(REPLANS) == 0 and bb.get(BLOCKED) == frozenset()
    assert bb.get(NAV).node == "A" and bb.get(NAV).heading == 90.0
    assert ctx.base.clock is ctx.clock is ctx.camera.clock
    reset_blackboard()
    assert not py_trees.blackboard.Blackboard.storage


def test_tick_until_ticks_on_the_virtual_clock_and_says_what_ran():
    base = FakeBase(battery_v=24.0)
    ctx = robot_context(base=base)
    guard = BatteryLow(22.5, 2.0)
    guard.setup(context=ctx)
    tick(guard, ctx)        # a good battery at the start (one low from the start is refused)
    base.battery_v = 22.0   # then it drops: the guard trips once 2 s of readings are in
    n = tick_until(guard, lambda b: b.status == Status.SUCCESS, max_ticks=100)
    assert n == 41 and ctx.clock.now() == pytest.approx(2.0)
    never = CollisionDetected()
    never.setup(context=ctx)
    with pytest.raises(AssertionError, match=r"Collision\?: condition not met after 5 ticks "
                                             r"\(0.25 s\); status FAILURE"):
        tick_until(never, lambda b: b.status == Status.SUCCESS, max_ticks=5)
    with pytest.raises(TypeError, match="no behaviour was set up with a RobotContext"):
        tick(CollisionDetected())


def test_the_fixtures_of_the_plugin(robot, fake_base, fake_camera, virtual_clock, blackboard):
    assert robot.base is fake_base and robot.camera is fake_camera and robot.clock is virtual_clock
    assert blackboard.get(NAV).node == "A"
    guard = CollisionDetected()
    guard.setup(context=robot)
    fake_base.at(0.5, bumper=True)
    tick_until(guard, lambda b: b.status == Status.SUCCESS, max_ticks=20)
    assert virtual_clock.now() == pytest.approx(0.5)


def test_the_plugin_and_the_kit_are_installed_with_the_package():
    dist = importlib.metadata.distribution("gridbt")
    eps = {(e.group, e.name): e.value for e in dist.entry_points}
    assert eps[("pytest11", "gridbt")] == "gridbt.testing.plugin"
    files = {str(f) for f in dist.files or []}
    import gridbt.testing.plugin as plugin

    assert plugin.__file__ and "gridbt/testing" in plugin.__file__.replace("\\", "/")
    assert not files or any("gridbt" in f for f in files)
