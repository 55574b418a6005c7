"""Guard conditions re-checked every tick above the route (thresholds: `guards:`, see
`gridbt.bt.guard_config`)."""

from __future__ import annotations

import math
import statistics
from collections import deque

from py_trees.common import Access, Status
from py_trees.composites import Sequence

from gridbt.bt.actions import SafeStop
from gridbt.bt.context import NAV, SENSORS, NavState, RobotBehaviour
from gridbt.bt.guard_config import SLEEP_V, GuardsConfig, battery_limit_v
from gridbt.hw.interfaces import SensorFrame


class Condition(RobotBehaviour):
    """A question about the world: SUCCESS when true, FAILURE when false (never RUNNING)."""

    def __init__(self, name: str) -> None:
        super().__init__(name)

    def update(self) -> Status:
        return Status.SUCCESS if self.check() else Status.FAILURE

    def check(self) -> bool:
        raise NotImplementedError


class SensorCondition(Condition):
    """A condition on the latest SensorFrame from the blackboard."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(SENSORS, access=Access.READ)


class CollisionDetected(SensorCondition):
    """Collision? — the bumper is pressed."""

    def __init__(self, name: str = "Collision?") -> None:
        super().__init__(name)

    def check(self) -> bool:
        return bool(self.bb.get(SENSORS).bumper)


class RobotFault(SensorCondition):
    """Refused or stalled? — the bumper is already pressed on the first tick (the mission
    is refused before anything moves), or a commanded motion shows no measured motion:
    the set-point asked for more than 20 mm/s or 5 deg/s for `stall_s` on end while the
    odometry (the encoders on the I/O board, the robot's own on REST) moved under 5 mm
    and 1.5 deg. `reason` says which, naming what stopped counting. For `bump_hold_s`
    after a bump (the bumper closing: the robot's daemon ignores motion then) a motion that
    does not come is no stall: the count starts once the hold is over."""

    MOVING_MM_S, MOVING_DEG_S = 20.0, 5.0
    STILL_MM, STILL_DEG = 5.0, 1.5

    def __init__(self, stall_s: float, name: str = "Refused or stalled?",
                 bump_hold_s: float = 1.0) -> None:
        super().__init__(name)
        self.stall_s = stall_s
        self.bump_hold_s = bump_hold_s
        self._bumped_at: float | None = None
        self._pressed = False
        self.reason = "robot fault"
        self._first_tick = True
        self._since: tuple[float, float, float, float] | None = None  # t, x, y, phi

    def check(self) -> bool:
        frame = self.bb.get(SENSORS)
        first, self._first_tick = self._first_tick, False
        if first and frame.bumper:
            self.reason = "bumper pressed at the start"
            return True
        return self.stall_s > 0 and self._stalled(frame)

    def _stalled(self, frame: SensorFrame) -> bool:
        sp = self.context.setpoint
        o, t = frame.odometry, float(frame.stamp)
        if frame.bumper and not self._pressed:
            self._bumped_at = t     # a bump: the bumper closing
        self._pressed = frame.bumper
        if self._bumped_at is not None and t - self._bumped_at < self.bump_hold_s:
            self._since = None      # the robot's own bump hold, not a stall
            return False
        if math.hypot(sp.vx, sp.vy) < self.MOVING_MM_S and abs(sp.omega) < self.MOVING_DEG_S:
            self._since = None
            return False
        if self._since is None:
            self._since = (t, o.x, o.y, o.phi_deg)
            return False
        t0, x0, y0, p0 = self._since
        if (math.hypot(o.x - x0, o.y - y0) >= self.STILL_MM
                or abs(o.phi_deg - p0) >= self.STILL_DEG):
            self._since = (t, o.x, o.y, o.phi_deg)   # it moves: watch from here
            return False
        if t - t0 < self.stall_s:
            return False
        what = "the encoders" if "encoders" in frame.extra or "ticks" in frame.extra \
            else "the odometry"
        self.reason = (f"stalled: {what} stopped counting for {t - t0:.1f} s while "
                       f"commanded to move ({sp.vx:.0f}, {sp.vy:.0f} mm/s, "
                       f"{sp.omega:.0f} deg/s)")
        self.feedback_message = self.reason
        return True


class StopForFault(SafeStop):
    """Safe stop with the reason its `RobotFault` found."""

    def __init__(self, fault: RobotFault, name: str = "Safe stop (refused or stalled)") -> None:
        super().__init__(fault.reason, name=name)
        self.fault = fault

    def update(self) -> Status:
        self.reason = self.fault.reason
        return super().update()


class BatteryLow(SensorCondition):
    """Battery low? — the very first reading is below the limit (a battery already low
    when the mission starts is refused before anything moves), or the median of the
    readings of the last 2·`debounce_s` seconds is (once `debounce_s` of readings are in).

    A filtered value, not a run of consecutive low readings: with the voltage just below
    the threshold and noise around it, most readings are low but a run never lasts, and
    the guard must still trip. A clean drop trips after `debounce_s` (the median turns
    once half the window is low), a few low readings never do.

    The limit is `min_v`, or (None) the sleep voltage of `battery_type` (lead 22.5 V,
    NiMH 21.0 V; auto: the robot's reported `battery_type`, else lead), fixed at the first
    reading.
    """

    def __init__(self, min_v: float | None, debounce_s: float, name: str = "Battery low?",
                 battery_type: str = "lead") -> None:
        super().__init__(name)
        self.given_v = min_v
        self.battery_type = battery_type
        self.min_v = min_v if min_v is not None else SLEEP_V.get(battery_type, SLEEP_V["lead"])
        self.debounce_s = debounce_s
        self._readings: deque[tuple[float, float]] = deque()
        self._first: float | None = None
        self._refused = False

    def filtered_v(self) -> float | None:
        """Take this tick's reading in; the median of the window, None until it is full."""
        frame = self.bb.get(SENSORS)
        t, v = float(frame.stamp), float(frame.battery_v)
        if self._readings and t < self._readings[-1][0]:  # another run's clock
            self._readings.clear()
            self._first = None
        if math.isfinite(v) and (not self._readings or t > self._readings[-1][0]):
            self._readings.append((t, v))
        if self._first is None:
            self._first = t
            self.min_v = battery_limit_v(
                GuardsConfig(battery_type=self.battery_type,  # type: ignore[arg-type]
                             battery_min_v=self.given_v), frame.extra.get("battery_type"))
            self._refused = math.isfinite(v) and v < self.min_v
        while self._readings and self._readings[0][0] < t - 2.0 * self.debounce_s:
            self._readings.popleft()
        if not self._readings or t - self._first < self.debounce_s:
            return None
        return statistics.median(r[1] for r in self._readings)

    def check(self) -> bool:
        v = self.filtered_v()
        if self._refused:
            self.feedback_message = f"below {self.min_v:g} V at the start"
            return True
        return v is not None and v < self.min_v


class QuitRequested(Condition):
    """Quit requested? — the operator (key, signal or script) asked to quit."""

    def __init__(self, name: str = "Quit requested?") -> None:
        super().__init__(name)

    def check(self) -> bool:
        return self.context.operator.quit_requested


class Paused(Condition):
    """Paused? — the operator asked to pause."""

    def __init__(self, name: str = "Paused?") -> None:
        super().__init__(name)

    def check(self) -> bool:
        return self.context.operator.paused


class AtNode(Condition):
    """At goal I? — the robot has arrived at the goal node: the route brought it there, the
    final turn (when the goal has a heading) made it face that way, and it came to rest
    within `tolerance_mm` of the node by its own estimate (placed by the node's crossing, or
    reckoned on odometry: `nav.arrival`). A robot that never moved (start = goal) is there."""

    def __init__(self, node: str, heading: float | None = None, name: str | None = None,
                 tolerance_mm: float = 25.0) -> None:
        super().__init__(name or f"At goal {node}?")
        self.node = node
        self.heading = heading
        self.tolerance_mm = tolerance_mm
        self.bb = self.attach_blackboard_client(name=self.name)
        self.bb.register_key(NAV, access=Access.READ)

    def check(self) -> bool:
        nav = self.bb.get(NAV)
        if nav.node != self.node or nav.edge is not None:
            self.feedback_message = "not at the node"
            return False
        if self.heading is not None and \
                abs((nav.heading - self.heading + 180.0) % 360.0 - 180.0) >= 1e-6:
            self.feedback_message = "not facing the goal's heading"
            return False
        arrival = nav.arrival
        if arrival is None:  # no edge driven: only turns on the start node, or nothing
            self.feedback_message = "never left it" if nav.last_node is None else "no arrival"
            return nav.last_node is None
        ok = (arrival.node == self.node and arrival.at_rest
              and abs(arrival.residual_mm) <= self.tolerance_mm)
        if ok and arrival.unsure is not None:
            self.feedback_message = f"arrival unsure: {arrival.unsure}"
            return False
        self.feedback_message = (f"arrived ({arrival.how}, {arrival.residual_mm:+.0f} mm)"
                                 if ok else f"stopped {arrival.residual_mm:+.0f} mm off")
        result: bool = ok
        return result


def robot_guard(stall_s: float, bump_hold_s: float = 1.0) -> Sequence:
    """`Robot guard: Refused or stalled? → Safe stop (…)`: a bumper pressed at the start,
    or a stalled motion, ends the mission with the reason the condition found."""
    fault = RobotFault(stall_s, bump_hold_s=bump_hold_s)
    return Sequence("Robot guard", memory=False, children=[fault, StopForFault(fault)])


def arrival_unsure(nav: NavState) -> str | None:
    """The figures of an arrival at rest on the node it stands on that cannot be trusted
    (what the camera saw of the node against what was driven), or None. The end path asks
    when the tree failed without naming a reason (`At goal I?` refused the arrival): the
    mission then ends with `arrival unsure` and these figures, never SUCCESS."""
    arrival = nav.arrival
    if arrival is None or arrival.node != nav.node or nav.edge is not None:
        return None
    if arrival.evidence is not None and arrival.unsure is not None:
        return arrival.evidence.detail()
    return None
