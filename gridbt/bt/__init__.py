"""The public face for plugin authors: what a behaviour or a node action needs, in one place.

    from gridbt.bt import SENSORS, Access, RobotBehaviour, SensorFrame, Status, doc

- the behaviour contract: `RobotBehaviour` (takes the `RobotContext` from
  `setup(context=...)`), `RobotContext` (base, camera, clock, operator, `command`, `stop`,
  `event`), py_trees' `Status` and `Access`;
- the blackboard keys, each a typed `Key` (`NAV.read(bb)` is a `NavState`), and the types
  they hold (`SensorFrame`, `Frame`, `LineObservation`, `NavState`, `Outcome`,
  `Progress`, `ObstacleState`, `Arrival`; `Pose`, `Velocity`) and `FORWARD_SENSORS`, the
  IR sensors that look ahead;
- route steps for the Route (`RouteStep`, `NodeActions`);
- config helpers (`doc` for a plugin's `Config` fields) and the errors (`ConfigError`,
  `InputError`, `GridbtError`).

The names are loaded when first used, so importing one module of this package (the
mission loader reads `gridbt.bt.guard_config`) does not load py_trees.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from py_trees.common import Access, Status

    from gridbt.bt.context import (
        BLOCKED,
        FRAME,
        LINE,
        MOTIONS,
        NAV,
        OBSTACLE,
        OUTCOME,
        PLAN,
        PROGRESS,
        REPLANS,
        SENSORS,
        Arrival,
        Key,
        NavState,
        ObstacleState,
        Operator,
        Outcome,
        Progress,
        RobotBehaviour,
        RobotContext,
    )
    from gridbt.bt.skills.at_node import NodeActions
    from gridbt.bt.skills.base import RouteStep
    from gridbt.config.schema import doc
    from gridbt.control.collision import FORWARD_SENSORS
    from gridbt.errors import ConfigError, GridbtError, InputError
    from gridbt.hw.interfaces import Frame, Pose, SensorFrame, Velocity
    from gridbt.perception.observation import LineObservation

#: Where each public name is defined.
_HOME = {
    "Access": "py_trees.common", "Status": "py_trees.common",
    **{name: "gridbt.bt.context" for name in (
        "BLOCKED", "FRAME", "LINE", "MOTIONS", "NAV", "OBSTACLE", "OUTCOME", "PLAN",
        "PROGRESS", "REPLANS", "SENSORS", "Arrival", "Key", "NavState", "ObstacleState",
        "Operator", "Outcome", "Progress", "RobotBehaviour", "RobotContext")},
    "NodeActions": "gridbt.bt.skills.at_node", "RouteStep": "gridbt.bt.skills.base",
    "doc": "gridbt.config.schema",
    "ConfigError": "gridbt.errors", "GridbtError": "gridbt.errors", "InputError": "gridbt.errors",
    "Frame": "gridbt.hw.interfaces", "Pose": "gridbt.hw.interfaces",
    "SensorFrame": "gridbt.hw.interfaces", "Velocity": "gridbt.hw.interfaces",
    "LineObservation": "gridbt.perception.observation",
    "FORWARD_SENSORS": "gridbt.control.collision",
}

__all__ = [
    "FORWARD_SENSORS",
    "BLOCKED",
    "FRAME",
    "LINE",
    "MOTIONS",
    "NAV",
    "OBSTACLE",
    "OUTCOME",
    "PLAN",
    "PROGRESS",
    "REPLANS",
    "SENSORS",
    "Access",
    "Arrival",
    "ConfigError",
    "Frame",
    "GridbtError",
    "InputError",
    "Key",
    "LineObservation",
    "NavState",
    "NodeActions",
    "ObstacleState",
    "Operator",
    "Outcome",
    "Pose",
    "Progress",
    "RobotBehaviour",
    "RobotContext",
    "RouteStep",
    "SensorFrame",
    "Status",
    "Velocity",
    "doc",
]


def __getattr__(name: str) -> Any:
    """Load a public name from its home module the first time it is asked for."""
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'gridbt.bt' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
