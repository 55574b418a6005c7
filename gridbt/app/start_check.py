"""The start checked against the node markers on the floor, before anything moves.

A robot put down at the wrong node, or facing the wrong way, would count crossings from
the wrong place. When the grid has markers (`gridbt.world.markers`) and the camera sees
one at the start, the pose it gives (`gridbt.perception.markers.robot_pose_from`) must be
the mission's start node and heading; otherwise the run is refused (an InputError, exit
2) with what the camera sees. No marker in view: the start stands as given.
With `start: {from_marker: true}` the marker decides instead (`start_from_marker`): the
run starts from the node and heading it gives, and without one in view it is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gridbt.errors import InputError
from gridbt.hw.interfaces import Camera, Pose
from gridbt.perception.camera import CameraModel
from gridbt.perception.markers import MarkerSighting, read_markers, robot_pose_from
from gridbt.world.grid import Grid
from gridbt.world.markers import Marker

#: the pose a marker gives must lie within this of the start node, mm
START_TOLERANCE_MM = 150.0
#: and face within this of the start heading, degrees
START_TOLERANCE_DEG = 30.0


@dataclass(frozen=True)
class MarkerFix:
    """What a marker seen at the start says: the marker, the robot's pose and the node
    nearest to it (with the distance to it, mm)."""

    marker: Marker
    sighting: MarkerSighting
    pose: Pose
    node: str
    node_distance_mm: float


def _compass(deg: float) -> str:
    names = {0: "E", 90: "N", 180: "W", 270: "S"}
    d = round(deg % 360.0 / 90.0) * 90 % 360
    return names[d] if abs((deg - d + 180.0) % 360.0 - 180.0) < 20.0 else f"{deg % 360.0:.0f}°"


def fix_from_markers(grid: Grid, camera: Camera, model: CameraModel | None
                     ) -> MarkerFix | None:
    """Where the markers in the camera's current frame put the robot (the nearest marker of
    the grid's), or None when the grid has no markers, none is in view or there is no
    calibration to put them on the floor."""
    markers = grid.markers
    if markers is None or not len(markers) or model is None:
        return None
    for s in read_markers(camera.grab().image, model, markers.dictionary):
        m = markers.by_id(s.id)
        if m is None:
            continue
        pose = robot_pose_from(s, m, grid.position(m.node))
        if pose is None:
            continue
        d = np.hypot(*(grid.xy - (pose.x, pose.y)).T)
        i = int(np.argmin(d))
        return MarkerFix(m, s, pose, grid.names[i], float(d[i]))
    return None


def check_start(grid: Grid, node: str, heading_deg: float, camera: Camera,
                model: CameraModel | None) -> MarkerFix | None:
    """Refuse (InputError) a start the markers in view contradict; the fix, if any."""
    fix = fix_from_markers(grid, camera, model)
    if fix is None:
        return None
    dh = (fix.pose.phi_deg - heading_deg + 180.0) % 360.0 - 180.0
    if fix.node == node and fix.node_distance_mm <= START_TOLERANCE_MM \
            and abs(dh) <= START_TOLERANCE_DEG:
        return fix
    seen = fix.sighting
    where = (f"at {fix.node}" if fix.node_distance_mm <= START_TOLERANCE_MM
             else f"{fix.node_distance_mm:.0f} mm from {fix.node}, the nearest node")
    raise InputError(
        f"start: the camera sees marker {fix.marker.id} (node {fix.marker.node}) "
        f"{seen.distance_mm or math.nan:.0f} mm away: the robot stands {where} facing "
        f"{_compass(fix.pose.phi_deg)}, not at {node} facing {_compass(heading_deg)} as the "
        "mission's start says; put it there, or correct `start:`")


def start_from_marker(grid: Grid, camera: Camera, model: CameraModel | None
                      ) -> tuple[str, float, MarkerFix]:
    """`start: {from_marker: true}`: the node and heading (the nearest of the grid's four
    directions) the marker in view puts the robot at, with the fix. Refused (InputError)
    when the grid has no markers, none is in view, or the pose it gives is not on a node
    facing along the grid (within START_TOLERANCE_MM and START_TOLERANCE_DEG)."""
    if grid.markers is None or not len(grid.markers):
        raise InputError(f"start: from_marker: true, but grid {grid.name} has no markers "
                         "(`markers:` in the grid file)")
    if model is None:
        raise InputError("start: from_marker: true needs a camera calibration to put the "
                         "marker on the floor")
    fix = fix_from_markers(grid, camera, model)
    if fix is None:
        raise InputError(f"start: from_marker: true, but the camera sees none of grid "
                         f"{grid.name}'s {len(grid.markers)} markers; put the robot on a "
                         "marked node with its marker in view, or give `start:` without "
                         "from_marker")
    heading = round(fix.pose.phi_deg / 90.0) * 90.0 % 360.0
    dh = (fix.pose.phi_deg - heading + 180.0) % 360.0 - 180.0
    if fix.node_distance_mm > START_TOLERANCE_MM or abs(dh) > START_TOLERANCE_DEG:
        raise InputError(
            f"start: from_marker: the camera sees marker {fix.marker.id} (node "
            f"{fix.marker.node}): the robot stands {fix.node_distance_mm:.0f} mm from "
            f"{fix.node}, the nearest node, facing {fix.pose.phi_deg % 360.0:.0f}°; put it on "
            f"the node (within {START_TOLERANCE_MM:g} mm) facing along the grid (within "
            f"{START_TOLERANCE_DEG:g}°)")
    return fix.node, heading, fix


__all__ = ["MarkerFix", "check_start", "fix_from_markers", "start_from_marker"]
