"""What the tape detector is told and what it reports: `VisionConfig`, `LineObservation`.

Pure data (no OpenCV), so the controllers, the blackboard, the trace and mission loading
use them without loading the detector (`gridbt.perception.detector`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from gridbt.config.schema import doc


@dataclass(frozen=True)
class VisionConfig:
    """Mission section `vision:`; pixel sizes are at 160x120 and scaled with the image."""

    rows: tuple[float, float] = doc("look-ahead rows (far, near) at 160x120, 0-based", (35, 55))
    row_band: int = doc("rows either side of each look-ahead row that are averaged", 1,
                        ge=0, le=10)
    threshold: float | Literal["auto"] = doc(
        "Cr >= threshold is tape (OpenCV 0-255 YCrCb); `auto` (default) = Otsu's threshold "
        "of each frame, at least auto_min: it follows the light (half as bright, worn tape, "
        "a shadow) where a fixed 174 loses the tape", "auto")
    auto_min: float = doc("lowest threshold `auto` may choose (a frame without tape)", 150.0,
                          ge=128, le=255)
    open_height: int = doc("vertical opening height, px: taller than a crossing tape looks",
                           7, ge=1, le=60)
    open_height_near: int = doc(
        "the same below `near_from_row`, px: a crossing tape near the robot looks thicker "
        "(15: one 200 mm ahead, the nearest the lab camera sees, where its distance is "
        "least off)", 15, ge=1, le=60)
    near_from_row: float = doc("where the near part of the image begins, row at 160x120 "
                               "(below the look-ahead rows)", 70.0, ge=0)
    min_run_px: float = doc("narrowest run that counts as tape, px", 2.0, gt=0)
    max_run_px: float = doc("a run wider than this (px) is tape beside something less red "
                            "(a terracotta tile): the tape is its reddest part", 24.0, gt=0)
    crossing_min_width: float = doc(
        "a removed blob at least this fraction of the image wide is a crossing tape", 0.2,
        gt=0, le=1)
    start_u: float = doc("where to look first without a previous estimate (fraction of width)",
                         0.5, ge=0, le=1)
    exposure_level: float = doc(
        "a frame whose floor (its median luma, 0-255) is darker than this is brightened to it "
        "before the tape is looked for: the tape's redness (Cr − 128) falls with the light, "
        "the threshold's floor does not (0: off). Default: ~0.55 of the lab's light; "
        "brighter frames are left as they are (gain brings noise too)", 110.0, ge=0, le=255)
    min_level: float = doc("below this floor level the frame is too dark to see the tape "
                           "in (the line is lost, reason `too dark`), 0-255", 30.0, ge=0,
                           le=255)
    tape_width_mm: float = doc("tape width, for the quality figure", 19.0, gt=0)
    min_quality: float = doc("below this quality the line counts as lost", 0.3, ge=0, le=1)


#: The image size the vision's pixel figures (rows, band, opening) are given for.
REF_W, REF_H = 160, 120


def row_centre(row: float, height: int) -> int:
    """The image row (0-based) a look-ahead row given at 160x120 falls on in an image
    `height` rows high."""
    return int(round((row + 0.5) * height / REF_H - 0.5))


def rows_outside(vision: VisionConfig, width: int, height: int) -> list[float]:
    """The look-ahead rows that fall outside a width×height image."""
    return [r for r in vision.rows if not 0 <= row_centre(r, height) < height]


@dataclass(frozen=True)
class LineObservation:
    """What one frame says about the tape. Robot frame: x forward, y left, mm.

    `points_px`/`points_mm`: line centres at the far and near look-ahead rows (fewer when
    lost). `heading_deg`: tape direction relative to robot forward, counter-clockwise
    positive. `offset_mm`: signed perpendicular distance from the robot centre to the tape
    line, positive = tape to the left. `crossing_distance_mm`: how far ahead (robot x)
    the crossing tape meets the followed line, `crossing_heading_deg` its direction (the
principal axis of its floor points, −90..90°). `quality` in [0, 1]: the worse look-ahead
    row's product of row coverage in its band, Cr contrast above the threshold (full at
    20) and, with a camera, how well the run's width matches the tape's. `stamp`: the
    frame's capture time, copied from `detect_line(..., stamp=frame.stamp)`.
    """

    points_px: tuple[tuple[float, float], ...]
    points_mm: tuple[tuple[float, float], ...] | None
    heading_deg: float | None
    offset_mm: float | None
    crossing_seen: bool
    crossing_distance_mm: float | None
    quality: float
    lost: bool
    reason: str | None
    threshold: float = 0.0
    crossing_px: tuple[float, float] | None = None
    runs_px: tuple[tuple[float, float, float], ...] = ()   # (v, u_left, u_right) per row
    stamp: float | None = None
    crossing_heading_deg: float | None = None   # the crossing tape's direction, robot frame
    level: float | None = None   # the floor's level (median luma, 0-255) as the camera saw it

    def to_json(self) -> dict[str, Any]:
        """The `gridbt vision --json` object."""
        return {
            "lost": self.lost, "reason": self.reason,
            "points_px": [[round(u, 3), round(v, 3)] for u, v in self.points_px],
            "points_mm": None if self.points_mm is None
            else [[round(x, 2), round(y, 2)] for x, y in self.points_mm],
            "heading_deg": None if self.heading_deg is None else round(self.heading_deg, 3),
            "offset_mm": None if self.offset_mm is None else round(self.offset_mm, 2),
            "crossing": {"seen": self.crossing_seen,
                         "distance_mm": None if self.crossing_distance_mm is None
                         else round(self.crossing_distance_mm, 1)},
            "quality": round(self.quality, 3),
        }
