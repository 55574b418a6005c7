"""Line-following and turn control: pure functions and small stateful controllers."""

from __future__ import annotations

from dataclasses import dataclass

from gridbt.schema import doc


@dataclass(frozen=True)
class ControlConfig:
    """Mission section `control:`; the `fastest` planner reads the same speeds."""

    speed_mm_s: float = doc("cruise speed along an edge, mm/s", 200.0, gt=0, le=2000)
    turn_speed_deg_s: float = doc("turn rate in place, deg/s", 90.0, gt=0, le=720)
