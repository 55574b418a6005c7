"""A pose on the grid: a node and, optionally, the heading to face there (degrees
counter-clockwise from east, world frame). The one node pose type: the mission's start
(always with a heading), its goal and stops, and the places the visit order is costed
between."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class NodePose:
    """A node and an optional heading in degrees (world frame)."""

    node: str
    heading: float | None = None


__all__ = ["NodePose"]
