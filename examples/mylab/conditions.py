"""A condition: a question about the world that only reads (SUCCESS = yes, FAILURE = no)."""

from __future__ import annotations

from dataclasses import dataclass

from gridbt.bt import FORWARD_SENSORS, SENSORS, Access, RobotBehaviour, Status, doc


class FrontCloser(RobotBehaviour):
    """Front closer than 0.3 m? — a forward IR sensor reads nearer than `distance_m`."""

    name_format = "Front closer than {distance_m:g} m?"

    @dataclass(frozen=True)
    class Config:
        distance_m: float = doc("how near counts, m (the sensors see 0.04-0.41 m)", 0.3,
                                gt=0.04, le=0.41)

    def __init__(self, name: str = "Front closer?", distance_m: float = 0.3) -> None:
        super().__init__(name)
        self.distance_m = distance_m
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(SENSORS, access=Access.READ)

    def update(self) -> Status:
        sensors = SENSORS.read(self.bb)
        nearest = min(sensors.distances_m[i] for i in FORWARD_SENSORS)
        self.feedback_message = f"{nearest:.2f} m"
        return Status.SUCCESS if nearest < self.distance_m else Status.FAILURE
