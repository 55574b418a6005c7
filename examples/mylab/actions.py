"""A node action: something to do on arrival at a node, before the robot moves on."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from gridbt.bt import NAV, SENSORS, Access, ConfigError, RobotBehaviour, Status, doc


class MarkVisit(RobotBehaviour):
    """Mark visit — append where the robot stands (node, time, odometry) to a JSON-lines file."""

    @dataclass(frozen=True)
    class Config:
        path: str = doc("file to append to (its folder must exist)", "visits.jsonl")

        def __post_init__(self) -> None:
            if not Path(self.path).resolve().parent.is_dir():
                raise ConfigError("path", f"folder of {self.path!r} does not exist")

    def __init__(self, name: str = "Mark visit", path: str = "visits.jsonl") -> None:
        super().__init__(name)
        self.path = Path(path)
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(NAV, access=Access.READ)
        self.bb.register_key(SENSORS, access=Access.READ)

    def update(self) -> Status:
        nav = NAV.read(self.bb)
        sensors = SENSORS.read(self.bb)
        odom = sensors.odometry if sensors is not None else None
        record = {"node": nav.node, "t": round(self.context.clock.now(), 3),
                  "odometry_mm": None if odom is None else [round(odom.x, 1), round(odom.y, 1)]}
        with self.path.open("a", encoding="utf-8") as fh:
            fh.write(json.dumps(record) + "\n")
        self.context.event("visit marked", node=nav.node, path=str(self.path))
        return Status.SUCCESS
