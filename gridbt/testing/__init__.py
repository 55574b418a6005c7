"""Test your own behaviours without a robot: fakes, a virtual clock, a wired context, a ticker.

    from py_trees.common import Status
    from gridbt.testing import FakeBase, robot_context, tick_until

    def test_my_guard_trips_below_23_v():
        ctx = robot_context(base=FakeBase(battery_v=24.0))
        guard = BatteryBelow(name="Battery below 23 V?", min_v=23.0)
        guard.setup(context=ctx)
        ctx.base.at(1.0, battery_v=22.0)           # from t = 1 s the battery reads 22 V
        tick_until(guard, lambda b: b.status == Status.SUCCESS, max_ticks=40)
        assert ctx.clock.now() >= 1.0

- `VirtualClock`: time moves only when told, so debounces and waits are tested exactly.
- `FakeBase`: records every set-point (`commands`, `last`), reports scripted sensors
  (bumper, the 9 IR distances, battery, odometry; `at(t, ...)` schedules changes) and,
  with `kinematic=True`, moves its odometry pose by the commanded velocity.
- `FakeCamera`: scripted frames (one image, a list, or a function of time) and, if you
  like, scripted line observations; `TapeCamera` renders tape seen from the base's pose.
- `robot_context(...)`: a RobotContext on the fakes, with the run's blackboard keys given
  the values the executive starts a run with (`reset_blackboard()` clears everything).
- `sense(ctx)`, `step(ctx, dt)`, `tick(behaviour, ctx)` and `tick_until(tree_or_behaviour,
  predicate, max_ticks)`: what the executive does every tick (sensors and the camera
  frame to the blackboard, one tick, time moves on), without the executive.

Installed with gridbt; its pytest plugin (entry point `pytest11`) provides the fixtures
`virtual_clock`, `fake_base`, `fake_camera`, `robot` and `blackboard` (see
`gridbt.testing.plugin`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Access, Status

from gridbt.bt.context import (
    FRAME,
    LINE,
    RUN_KEYS,
    SENSORS,
    NavState,
    Operator,
    RobotBehaviour,
    RobotContext,
    first_values,
)
from gridbt.control.collision import FORWARD_SENSORS
from gridbt.control.kinematics import integrate_pose
from gridbt.hw.interfaces import Frame, Pose, SensorFrame, Velocity
from gridbt.perception.camera import CameraModel
from gridbt.perception.observation import LineObservation

__all__ = [
    "FakeBase", "FakeCamera", "TapeCamera", "VirtualClock", "blackboard_client",
    "reset_blackboard", "robot_context", "sense", "step", "tick", "tick_until",
]

#: Where the robot's IR sensors see nothing (their range ends at 0.41 m).
FAR_M = 0.41


class VirtualClock:
    """A clock that only moves when told: `advance(dt)`, `sleep_until(t)` or `t = ...`."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = float(t)

    def now(self) -> float:
        """The virtual time, s."""
        return self.t

    def sleep_until(self, t: float) -> None:
        """Jump to t (never backwards)."""
        self.t = max(self.t, float(t))

    def advance(self, dt: float) -> None:
        """Move on by dt seconds."""
        self.t += float(dt)


class FakeBase:
    """A robot base for tests: records set-points, reports scripted sensors.

    Sensors are plain attributes (`bumper`, `battery_v`, `distances_m` of the 9 IR sensors,
    sensor n at 40°·n from forward, `pose` = odometry, `velocity`); `at(t, **changes)`
    schedules changes from clock time t on (`front_m=` sets the three forward sensors).
    `commands` lists (t, vx, vy, omega) of every set-point, `stop()` included; `last` is
    the latest. With `kinematic=True`, `advance(dt)` moves the pose by the last set-point
    (exactly, no slip) and advances the clock. `outputs` logs digital outputs (t, n, on).
    `fail_read` makes `read()` raise it (a dead I/O board).
    """

    def __init__(self, clock: VirtualClock | None = None, *, battery_v: float = 24.0,
                 bumper: bool = False, distances_m: Sequence[float] = (FAR_M,) * 9,
                 pose: Pose | None = None, kinematic: bool = False,
                 fail_read: Exception | None = None) -> None:
        self.clock = clock if clock is not None else VirtualClock()
        self.battery_v = battery_v
        self.bumper = bumper
        self.distances_m = tuple(distances_m)
        self.pose = pose or Pose()
        self.velocity = Velocity()
        self.kinematic = kinematic
        self.commands: list[tuple[float, float, float, float]] = []
        self.outputs: list[tuple[float, int, bool]] = []
        self.fail_read = fail_read
        self.closed = False
        self._script: list[tuple[float, dict[str, Any]]] = []

    # ----- scripting ------------------------------------------------------------------
    def at(self, t: float, **changes: Any) -> FakeBase:
        """From clock time t on, report these sensor values (bumper, battery_v, distances_m,
        front_m, pose, velocity). Returns the base, so calls chain."""
        known = {"bumper", "battery_v", "distances_m", "front_m", "pose", "velocity"}
        unknown = set(changes) - known
        if unknown:
            raise TypeError(f"FakeBase.at: unknown sensor(s) {sorted(unknown)} "
                            f"(known: {sorted(known)})")
        self._script.append((float(t), changes))
        self._script.sort(key=lambda item: item[0])
        return self

    def _apply_script(self) -> None:
        now = self.clock.now()
        while self._script and self._script[0][0] <= now + 1e-12:
            _, changes = self._script.pop(0)
            for key, value in changes.items():
                if key == "front_m":
                    d = list(self.distances_m)
                    for i in FORWARD_SENSORS:
                        d[i] = float(value)
                    self.distances_m = tuple(d)
                elif key == "distances_m":
                    self.distances_m = tuple(float(v) for v in value)
                else:
                    setattr(self, key, value)

    # ----- the Base protocol ----------------------------------------------------------
    def read(self) -> SensorFrame:
        """The scripted sensors now (stamp = the clock's time)."""
        if self.fail_read is not None:
            raise self.fail_read
        self._apply_script()
        return SensorFrame(stamp=self.clock.now(), odometry=self.pose, velocity=self.velocity,
                           bumper=bool(self.bumper), distances_m=self.distances_m,
                           battery_v=float(self.battery_v))

    def set_velocity(self, vx: float, vy: float, omega: float) -> None:
        """Record a set-point (mm/s, deg/s)."""
        self.commands.append((self.clock.now(), float(vx), float(vy), float(omega)))

    def stop(self) -> None:
        """Record a zero set-point."""
        self.commands.append((self.clock.now(), 0.0, 0.0, 0.0))

    def set_output(self, n: int, on: bool) -> None:
        """Record a digital output switched (t, n, on)."""
        self.outputs.append((self.clock.now(), int(n), bool(on)))

    def close(self) -> None:
        self.closed = True

    # ----- for tests ------------------------------------------------------------------
    @property
    def last(self) -> tuple[float, float, float]:
        """The latest set-point (vx, vy, omega), zero before any."""
        return self.commands[-1][1:] if self.commands else (0.0, 0.0, 0.0)

    @property
    def stopped(self) -> bool:
        """Is the latest set-point zero?"""
        return self.last == (0.0, 0.0, 0.0)

    def advance(self, dt: float) -> None:
        """Move time on by dt; a kinematic base follows its last set-point meanwhile."""
        if self.kinematic:
            vx, vy, w = self.last
            steps = max(1, int(dt / 0.005))
            h = dt / steps
            for _ in range(steps):
                self.pose = integrate_pose(self.pose, vx * h, vy * h, w * h)
            self.velocity = Velocity(vx, vy, w)
            assert math.isfinite(self.pose.x)
        if isinstance(self.clock, VirtualClock):
            self.clock.advance(dt)
        else:
            self.clock.sleep_until(self.clock.now() + dt)

    def moved(self, pose: Pose) -> None:
        """Put the odometry at `pose`."""
        self.pose = replace(pose)


class FakeCamera:
    """A camera for tests: a new frame (seq + 1, stamp = now) on every grab.

    `images` is one image, a list (one per grab; the last repeats) or a function of the
    clock's time returning an image (default: a blank 160x120 frame). `observations`
    scripts the line a skill would see, one per frame (the last repeats); `sense()` puts
    it on the blackboard under `line`, so a behaviour that reads the line can be tested
    without running the tape detector.
    """

    def __init__(self, clock: VirtualClock | None = None,
                 images: np.ndarray | Sequence[np.ndarray] | Callable[[float], np.ndarray]
                 | None = None,
                 observations: Sequence[LineObservation | None] | None = None) -> None:
        self.clock = clock if clock is not None else VirtualClock()
        self.images = images
        self.observations = list(observations) if observations is not None else None
        self.seq = 0
        self.closed = False

    def _image(self) -> np.ndarray:
        src = self.images
        if src is None:
            return np.zeros((120, 160, 3), np.uint8)
        if callable(src):
            return src(self.clock.now())
        if isinstance(src, np.ndarray):
            return src
        return src[min(self.seq - 1, len(src) - 1)]

    def grab(self) -> Frame:
        self.seq += 1
        return Frame(self._image(), self.clock.now(), self.seq)

    def observation(self) -> LineObservation | None:
        """The scripted line observation of the latest frame (None when not scripted)."""
        if not self.observations:
            return None
        return self.observations[min(self.seq - 1, len(self.observations) - 1)]

    def close(self) -> None:
        self.closed = True


class TapeCamera:
    """Renders the tape (world segments, mm) as the calibrated camera sees it from the
    base's odometry pose, without latency: for skills that follow the line."""

    def __init__(self, base: FakeBase, camera_model: CameraModel,
                 segments: Sequence[Sequence[Sequence[float]]] | np.ndarray,
                 covered: bool = False) -> None:
        self.base = base
        self.model = camera_model
        self.segments = np.asarray(segments, dtype=float)
        self.covered = covered
        self.seq = 0

    def grab(self) -> Frame:
        from gridbt.hw.sim.render import render_view

        self.seq += 1
        image = render_view(self.model, self.base.pose, None, self.segments,
                            covered=self.covered)
        return Frame(image, self.base.clock.now(), self.seq)

    def close(self) -> None:
        pass


# ----- the blackboard --------------------------------------------------------------------
def reset_blackboard() -> None:
    """Forget every blackboard key, value and client (between tests)."""
    py_trees.blackboard.Blackboard.clear()


def blackboard_client(name: str = "test") -> py_trees.blackboard.Client:
    """A client that may read and write every key of a run (`gridbt.bt.context`)."""
    bb = py_trees.blackboard.Client(name=name)
    for key in RUN_KEYS:
        bb.register_key(key, access=Access.WRITE)
    return bb


def robot_context(base: FakeBase | None = None, camera: Any = None,
                  clock: VirtualClock | None = None, *, camera_model: CameraModel | None = None,
                  operator: Operator | None = None, nav: NavState | None = None,
                  reset: bool = True) -> RobotContext:
    """A RobotContext on fakes (made as needed, sharing one clock) with the run's blackboard
    keys set as a run starts them (`nav` default: at A facing north); `reset=False` keeps
    what the blackboard holds."""
    clock = clock or (base.clock if base is not None else None) or VirtualClock()
    base = base if base is not None else FakeBase(clock)
    camera = camera if camera is not None else FakeCamera(clock)
    if reset:
        reset_blackboard()
    bb = blackboard_client("robot_context")
    for key, value in first_values(nav or NavState("A", 90.0)).items():
        bb.set(key, value)
    return RobotContext(base=base, camera=camera, clock=clock, operator=operator or Operator(),
                        camera_model=camera_model)


# ----- ticking ---------------------------------------------------------------------------
Target = py_trees.behaviour.Behaviour | py_trees.trees.BehaviourTree


def _root(target: Target) -> py_trees.behaviour.Behaviour:
    return target.root if isinstance(target, py_trees.trees.BehaviourTree) else target


def context_of(target: Target) -> RobotContext:
    """The RobotContext a behaviour (or any behaviour of a tree) was set up with."""
    for node in _root(target).iterate():
        if isinstance(node, RobotBehaviour) and node.has_context:
            return node.context
    raise TypeError(f"{_root(target).name}: no behaviour was set up with a RobotContext; "
                    "call setup(context=ctx) or pass context=ctx")


def sense(ctx: RobotContext) -> None:
    """What the executive does before each tick: sensors and the camera frame to the
    blackboard (and a FakeCamera's scripted line observation, if any)."""
    bb = blackboard_client("sense")
    SENSORS.write(bb, ctx.base.read())
    FRAME.write(bb, ctx.camera.grab())
    observation = getattr(ctx.camera, "observation", None)
    if callable(observation):
        obs = observation()
        if obs is not None:
            LINE.write(bb, obs)


def step(ctx: RobotContext, dt: float) -> None:
    """Let dt seconds pass (a kinematic FakeBase moves meanwhile)."""
    advance = getattr(ctx.base, "advance", None)
    if callable(advance):
        advance(dt)
    elif isinstance(ctx.clock, VirtualClock):
        ctx.clock.advance(dt)
    else:
        ctx.clock.sleep_until(ctx.clock.now() + dt)


def tick(target: Target, context: RobotContext | None = None) -> Status:
    """Sense, then tick a behaviour (or a tree) once; its status."""
    ctx = context or context_of(target)
    sense(ctx)
    if isinstance(target, py_trees.trees.BehaviourTree):
        target.tick()
    else:
        target.tick_once()
    return _root(target).status


def tick_until(target: Target, predicate: Callable[[py_trees.behaviour.Behaviour], bool],
               max_ticks: int = 1000, *, context: RobotContext | None = None,
               dt: float = 0.05) -> int:
    """Tick (sense, tick, let `dt` pass) until `predicate(root)` holds; the ticks it took.

    Fails the test (AssertionError) when it does not hold within `max_ticks`, saying what
    was running. Time moves on only between ticks, so after a return `ctx.clock.now()` is
    the time of the tick at which the predicate held.
    """
    ctx = context or context_of(target)
    root = _root(target)
    for n in range(1, max_ticks + 1):
        tick(target, ctx)
        if predicate(root):
            return n
        step(ctx, dt)
    tip = root.tip()
    raise AssertionError(f"{root.name}: condition not met after {max_ticks} ticks "
                         f"({max_ticks * dt:g} s); status {root.status.name}, running "
                         f"{tip.name if tip is not None else 'nothing'}")
