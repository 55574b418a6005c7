"""Node markers read on the way along a run: each one checks the node count.

Built by the tree builder for a run whose nodes have markers (`RunMarkers.for_run`); the
Follow line skills hand it each new frame. A marker of one of the run's nodes, seen in a
frame exposed at along-run `s`, puts the robot `a` mm past that node (its pose from the
marker, `gridbt.perception.markers.robot_pose_from`, projected on the run's direction),
so the node lies at `s − a`; `gridbt.control.relocalise` fixes the count when it
disagrees and measures the odometry's scale along the run for the nodes ahead. The trace
gets `marker seen` once per marker and `marker relocalised` for each fix.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from gridbt.control.progress import RunProgress
from gridbt.control.relocalise import relocalise, rescale
from gridbt.hw.interfaces import Pose
from gridbt.perception.camera import CameraModel
from gridbt.perception.markers import read_markers, robot_pose_from
from gridbt.world.grid import Grid
from gridbt.world.markers import Marker, MarkerSet

#: markers further than this from the robot are not used (their corners are a few pixels)
MAX_RANGE_MM = 900.0
#: the count is wrong when the marked node is more than this fraction of an edge from it
TOLERANCE_EDGES = 0.4


class RunMarkers:
    """The markers beside one straight run's nodes, and what they say about the count."""

    def __init__(self, grid: Grid, markers: MarkerSet, edges: list[tuple[str, str]],
                 lengths_mm: list[float]) -> None:
        self.grid = grid
        self.markers = markers
        #: node j of the run is the end of edge j
        self.nodes = [b for _, b in edges]
        self.here = {m.node: m for m in markers.markers if m.node in self.nodes}
        a, b = np.asarray(grid.position(edges[0][0])), np.asarray(grid.position(edges[0][1]))
        self.direction = (b - a) / max(float(np.hypot(*(b - a))), 1e-9)
        self.tolerance_mm = TOLERANCE_EDGES * min(lengths_mm)
        #: node j's distance from the run's start on the grid, mm
        self.grid_mm = [float(v) for v in np.cumsum(lengths_mm)]
        self.seen: set[int] = set()

    @classmethod
    def for_run(cls, grid: Grid, edges: list[tuple[str, str]],
                lengths_mm: list[float]) -> RunMarkers | None:
        """The run's markers, or None when none of its nodes has one."""
        markers = grid.markers
        if markers is None or not any(m.node in {b for _, b in edges} for m in markers.markers):
            return None
        return cls(grid, markers, edges, lengths_mm)

    def see(self, image: np.ndarray, camera: CameraModel | None, progress: RunProgress,
            then: Pose, event: Callable[..., Any]) -> None:
        """Check the count against the markers in a frame exposed at odometry pose `then`."""
        if camera is None or not progress.started:
            return
        s_then = progress.along(then)
        for s in read_markers(image, camera, self.markers.dictionary):
            m: Marker | None = self.markers.by_id(s.id)
            if m is None or m.node not in self.here or (s.distance_mm or math.inf) > MAX_RANGE_MM:
                continue
            pose = robot_pose_from(s, m, self.grid.position(m.node))
            if pose is None:
                continue
            past = float(np.dot(np.array([pose.x, pose.y]) - self.grid.position(m.node),
                                self.direction))
            j = self.nodes.index(m.node)
            node_s = s_then - past
            fix = relocalise(progress, j, node_s, self.tolerance_mm)
            scale = rescale(progress, j, node_s, self.grid_mm)
            if fix is not None:
                event("marker relocalised", marker=m.id, node=m.node,
                      counted=self.nodes[fix.counted], shift_mm=round(fix.shift_mm, 1),
                      odometry_scale=None if scale is None else round(scale, 4))
            elif m.id not in self.seen:
                event("marker seen", marker=m.id, node=m.node,
                      distance_mm=round(s.distance_mm or 0.0, 1))
            self.seen.add(m.id)


__all__ = ["RunMarkers"]
