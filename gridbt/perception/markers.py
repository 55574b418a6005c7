"""Reading node markers (AprilTag 36h11 by default) in camera frames, and where they put
the robot.

OpenCV's `cv2.aruco.ArucoDetector` finds the codes and their corners (refined to
sub-pixel; small frames are enlarged first, `MIN_WIDTH_PX`); the markers lie flat on the
floor, so the calibrated camera turns each corner into a floor point in the robot frame
(`CameraModel.unproject_many`) without a 3-D pose fit. A marker whose place on the floor
is known (`gridbt.world.markers`) then gives the robot's pose in the world: the rigid
motion that best takes the four corners seen (robot frame) onto the four corners laid
(world), least squares (`robot_pose_from`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from gridbt.hw.interfaces import Pose
from gridbt.perception.camera import CameraModel
from gridbt.world.markers import DEFAULT_DICTIONARY, DICTIONARIES, Marker


@dataclass(frozen=True)
class MarkerSighting:
    """One code seen in a frame: its id, corners (px, OpenCV order: the code's top-left,
    top-right, bottom-right, bottom-left) and, with a camera, the corners on the floor in
    the robot frame (mm)."""

    id: int
    corners_px: tuple[tuple[float, float], ...]
    corners_mm: tuple[tuple[float, float], ...] | None = None

    @property
    def centre_mm(self) -> tuple[float, float] | None:
        """The marker's centre on the floor, robot frame (mm)."""
        if self.corners_mm is None:
            return None
        c = np.asarray(self.corners_mm).mean(axis=0)
        return float(c[0]), float(c[1])

    @property
    def distance_mm(self) -> float | None:
        """From the robot centre to the marker's centre, mm."""
        c = self.centre_mm
        return None if c is None else math.hypot(*c)

    @property
    def side_mm(self) -> float | None:
        """The mean side of the square seen on the floor (a check on the calibration)."""
        if self.corners_mm is None:
            return None
        p = np.asarray(self.corners_mm)
        return float(np.mean(np.hypot(*(p - np.roll(p, -1, axis=0)).T)))


#: smaller frames are enlarged (bilinear) to at least this width before the search: a
#: 100 mm code 450 mm ahead is 15 px tall at 160x120, under 2 px per cell, too few for
#: the detector's contour and bit sampling
MIN_WIDTH_PX = 480


@functools.lru_cache(maxsize=8)
def _detector(dictionary: str) -> Any:
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICTIONARIES[dictionary][0]))
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 3
    params.minMarkerPerimeterRate = 0.02    # small codes far off
    return cv2.aruco.ArucoDetector(d, params)


def read_markers(image: np.ndarray, camera: CameraModel | None = None,
                 dictionary: str = DEFAULT_DICTIONARY) -> list[MarkerSighting]:
    """The codes of `dictionary` seen in a BGR (or grey) frame, nearest first when the
    camera is given (then each carries its corners on the floor)."""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    scale = max(1, int(math.ceil(MIN_WIDTH_PX / grey.shape[1])))
    if scale > 1:
        grey = cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_LINEAR)
    corners, ids, _ = _detector(dictionary).detectMarkers(grey)
    if ids is None:
        return []
    out = []
    for c, code in zip(corners, ids.ravel().tolist(), strict=True):
        # back to the frame's pixels (pixel centres: u = (u' + 0.5) / scale − 0.5)
        px = (np.asarray(c, dtype=float).reshape(4, 2) + 0.5) / scale - 0.5
        floor = None
        if camera is not None:
            pts = camera.unproject_many(px)
            if np.all(np.isfinite(pts)):
                floor = tuple((float(x), float(y)) for x, y in pts)
        out.append(MarkerSighting(int(code), tuple((float(u), float(v)) for u, v in px), floor))
    if camera is not None:
        out.sort(key=lambda s: s.distance_mm if s.distance_mm is not None else math.inf)
    return out


def robot_pose_from(sighting: MarkerSighting, marker: Marker,
                    node_xy: tuple[float, float]) -> Pose | None:
    """Where the robot stands (world pose) for a marker seen at `sighting.corners_mm` that
    lies beside the node at `node_xy`: the least-squares rigid motion robot -> world of the
    four corners (Kabsch in 2-D). None without floor corners."""
    if sighting.corners_mm is None:
        return None
    seen = np.asarray(sighting.corners_mm, dtype=float)
    laid = np.asarray(marker.corners_mm(node_xy), dtype=float)
    ms, ml = seen.mean(axis=0), laid.mean(axis=0)
    a, b = seen - ms, laid - ml
    # rotation angle maximising sum b·R a: atan2(Σ a×b, Σ a·b)
    angle = math.atan2(float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])),
                       float(np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])))
    c, s = math.cos(angle), math.sin(angle)
    t = ml - np.array([c * ms[0] - s * ms[1], s * ms[0] + c * ms[1]])
    return Pose(float(t[0]), float(t[1]), math.degrees(angle))


__all__ = ["MarkerSighting", "read_markers", "robot_pose_from"]
