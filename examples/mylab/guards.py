"""A guard: a condition the mission stops on. SUCCESS means "stop now, safely"."""

from __future__ import annotations

from dataclasses import dataclass

from gridbt.bt import SENSORS, Access, RobotBehaviour, Status, doc


class BatteryBelow(RobotBehaviour):
    """Battery below 23 V? — the battery has read below `min_v` for `hold_s` seconds."""

    name_format = "Battery below {min_v:g} V?"

    @dataclass(frozen=True)
    class Config:
        min_v: float = doc("stop below this battery voltage, V", gt=0)
        hold_s: float = doc("it must stay below this long, s", 1.0, ge=0)

    def __init__(self, name: str = "Battery below?", min_v: float = 23.0,
                 hold_s: float = 1.0) -> None:
        super().__init__(name)  # light: parameters only, no I/O
        self.min_v = min_v
        self.hold_s = hold_s
        self._low_since: float | None = None
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(SENSORS, access=Access.READ)

    def update(self) -> Status:
        sensors = SENSORS.read(self.bb)
        self.feedback_message = f"{sensors.battery_v:.2f} V"
        if sensors.battery_v >= self.min_v:
            self._low_since = None
            return Status.FAILURE
        if self._low_since is None:
            self._low_since = sensors.stamp
        return Status.SUCCESS if sensors.stamp - self._low_since >= self.hold_s \
            else Status.FAILURE
