"""Guard conditions re-checked every tick above the route (thresholds: `guards:`, see
`gridbt.bt.guard_config`)."""

from __future__ import annotations

import math
import statistics
from collections import deque

from py_trees.common import Access, Status

from gridbt.bt.context import NAV, SENSORS, RobotBehaviour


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


class BatteryLow(SensorCondition):
    """Battery low? — the median of the readings of the last 2·`debounce_s` seconds is below
    the threshold (once `debounce_s` of readings are in).

    A filtered value, not a run of consecutive low readings: with the voltage just below
    the threshold and noise around it, most readings are low but a run never lasts, and
    the guard must still trip. A clean drop trips after `debounce_s` (the median turns
    once half the window is low), a few low readings never do.
    """

    def __init__(self, min_v: float, debounce_s: float, name: str = "Battery low?") -> None:
        super().__init__(name)
        self.min_v = min_v
        self.debounce_s = debounce_s
        self._readings: deque[tuple[float, float]] = deque()
        self._first: float | None = None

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
        while self._readings and self._readings[0][0] < t - 2.0 * self.debounce_s:
            self._readings.popleft()
        if not self._readings or t - self._first < self.debounce_s:
            return None
        return statistics.median(r[1] for r in self._readings)

    def check(self) -> bool:
        v = self.filtered_v()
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
        self.feedback_message = (f"arrived ({arrival.how}, {arrival.residual_mm:+.0f} mm)"
                                 if ok else f"stopped {arrival.residual_mm:+.0f} mm off")
        result: bool = ok
        return result
