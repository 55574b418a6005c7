"""Guard conditions re-checked every tick above the route (thresholds: `guards:`, see
`gridbt.behaviours.config`)."""

from __future__ import annotations

from py_trees.common import Access, Status

from gridbt.behaviours.context import NAV, SENSORS, RobotBehaviour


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
    """Battery low? — below the threshold continuously for the debounce time."""

    def __init__(self, min_v: float, debounce_s: float, name: str = "Battery low?") -> None:
        super().__init__(name)
        self.min_v = min_v
        self.debounce_s = debounce_s
        self._low_since: float | None = None

    def check(self) -> bool:
        frame = self.bb.get(SENSORS)
        if frame.battery_v >= self.min_v:
            self._low_since = None
            return False
        if self._low_since is None:
            self._low_since = frame.stamp
        return frame.stamp - self._low_since >= self.debounce_s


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
    """At goal I? — the robot has arrived at the goal node: the route brought it there and
    it came to rest within `tolerance_mm` of the node by its own estimate (placed by the
    node's crossing, or reckoned on odometry: `nav.arrival`). A robot that never moved
    (start = goal) is there."""

    def __init__(self, node: str, name: str | None = None, tolerance_mm: float = 25.0) -> None:
        super().__init__(name or f"At goal {node}?")
        self.node = node
        self.tolerance_mm = tolerance_mm
        self.bb = self.attach_blackboard_client(name=self.name)
        self.bb.register_key(NAV, access=Access.READ)

    def check(self) -> bool:
        nav = self.bb.get(NAV)
        if nav.node != self.node or nav.edge is not None:
            self.feedback_message = "not at the node"
            return False
        arrival = nav.arrival
        if arrival is None:
            self.feedback_message = "never left it" if not nav.done else "no arrival"
            return not nav.done
        ok = (arrival.node == self.node and arrival.at_rest
              and abs(arrival.residual_mm) <= self.tolerance_mm)
        self.feedback_message = (f"arrived ({arrival.how}, {arrival.residual_mm:+.0f} mm)"
                                 if ok else f"stopped {arrival.residual_mm:+.0f} mm off")
        return ok
