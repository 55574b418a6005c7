"""What the executive tells its observers after each tick: a `TickRecord`, typed and
read-only (time, statuses, the active behaviour, set-point, sensors, line, events,
progress, the trace line as written). `RecordMaker` (ticks.py) builds it from the run's
state.

An observer (the live display, the control channel, the MCAP and Groot2 recorders, the
ground-truth scorers, the fleet's vehicle) gets only the record, never the `Executive`:
it cannot change the run it watches. The one live object in it is `tree`, the tree's root,
for the observers that draw the tree (display, Groot2); they read its statuses only.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import py_trees
from py_trees.common import Status

from gridbt.hw.interfaces import Frame, Pose, SensorFrame, Velocity
from gridbt.perception.observation import LineObservation

if TYPE_CHECKING:
    from gridbt.mission.loading import Mission


@dataclass(frozen=True)
class Where:
    """Where the mission stands after a tick (the trace's `progress`)."""

    last_node: str
    next_node: str | None
    edge: tuple[str, str] | None
    stop: str | None             # the stop the robot is on its way to (or at)
    stops_done: int
    stops_left: int
    replanned: bool              # the leg being driven was re-planned

    def to_json(self) -> dict[str, Any]:
        return {"last_node": self.last_node, "next_node": self.next_node,
                "edge": list(self.edge) if self.edge else None, "stop": self.stop,
                "stops_done": self.stops_done, "stops_left": self.stops_left,
                "replanned": self.replanned}


@dataclass(frozen=True)
class TickRecord:
    """One tick as the observers see it (module doc). Times are mission seconds."""

    t: float
    tick: int
    status: Status
    #: the mission's end reason (None while it runs or when it succeeded), and the
    #: traceback of an error that ended it
    reason: str | None
    error: str | None
    #: the name of the behaviour running now (the tree's tip)
    active: str | None
    setpoint: Velocity
    sensors: SensorFrame | None
    line: LineObservation | None
    frame: Frame | None
    events: tuple[Mapping[str, Any], ...]
    progress: Where
    node: str
    edge: tuple[str, str] | None
    heading: float
    paused: bool
    replans: int
    #: the route being driven (the last installed, after re-plans), every route installed
    #: and the leg each belongs to
    route: tuple[str, ...]
    routes: tuple[tuple[str, ...], ...]
    route_legs: tuple[int, ...]
    blocked: tuple[tuple[str, str], ...]
    mission: Mission
    tree: py_trees.behaviour.Behaviour
    #: the trace's JSON record of this tick (what the trace file has)
    trace: Mapping[str, Any]
    #: the simulator's ground truth: the true pose at this tick and where each node's tape
    #: really lies (None on hardware)
    truth: Pose | None = None
    tape: Mapping[str, tuple[float, float]] | None = None

    @property
    def ended(self) -> bool:
        """The run's last record: the mission has ended."""
        return self.status != Status.RUNNING

    @property
    def position(self) -> tuple[float, float] | None:
        """Where the robot is (ground truth in the simulator, else odometry), mm."""
        if self.truth is not None:
            return (self.truth.x, self.truth.y)
        if self.sensors is not None:
            return (self.sensors.odometry.x, self.sensors.odometry.y)
        return None


#: A tick observer: called after every tick with its record.
Observer = Callable[[TickRecord], None]
