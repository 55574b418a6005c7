"""Checkerboard calibration with OpenCV: images of a board -> a calibration file.

The replacement for the MATLAB toolbox the original used. Corners come from
`findChessboardCorners` + `cornerSubPix`; intrinsics from `calibrateCamera` over several
views (or reused from a calibration file); the extrinsics from `solvePnP` on the view of
the board lying on the floor. Board frame: origin at the first corner OpenCV reports, x
along the first row of corners, y across it so that z points up (towards the camera);
`pattern_in_robot` says where that corner is seen from the robot and how the board's
axes are turned.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from gridbt.errors import InputError
from gridbt.perception.camera import CameraModel

#: Reprojection error above which a calibration is suspect: a good one stays below 1 px.
GOOD_RMS_PX = 1.0
_SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-4)


#: Marks a file fitted without the board's place on the floor (`calib fit --origin-unknown`).
UNPLACED = ("board position on the floor not measured (calib fit --origin-unknown): floor "
            "points are relative to the board's first corner, not the robot")


@dataclass(frozen=True)
class FitReport:
    """How a fit went: errors in pixels, the views used, warnings for the operator.

    `checks` are (u, v, x_mm, y_mm): floor points of the check pixels, robot frame
    (x forward, y left), or NaN where a pixel's ray misses the floor.
    """

    rms_px: float                    # calibrateCamera RMS over all views (or the PnP view)
    extrinsic_rms_px: float          # reprojection RMS of the floor view with the result
    views: int
    origin_px: tuple[float, float]   # where the board origin is in the extrinsic image
    warnings: list[str] = field(default_factory=list)
    row_end_px: tuple[float, float] = (math.nan, math.nan)  # last corner of the first row
    checks: list[tuple[float, float, float, float]] = field(default_factory=list)


def check_pixels(resolution: tuple[int, int]) -> list[tuple[float, float]]:
    """Three pixels to check a calibration with a tape measure: the tape detector's near row
    (55 of 120) at a quarter and three quarters of the width, its far row (35) in the middle."""
    from gridbt.perception.detector import VisionConfig

    w, h = resolution
    far, near = (r * h / 120.0 for r in VisionConfig().rows)
    return [(round(w / 4), round(near)), (round(w / 2), round(far)),
            (round(3 * w / 4), round(near))]


def parse_board(text: str) -> tuple[int, int]:
    """'9x6' -> (9, 6) inner corners per row and column."""
    parts = text.lower().replace("×", "x").split("x")
    try:
        cols, rows = (int(p) for p in parts)
    except ValueError:
        raise InputError(f"--board: expected COLSxROWS inner corners like 9x6, got {text!r}") \
            from None
    if cols < 2 or rows < 2:
        raise InputError(f"--board: need at least 2x2 inner corners, got {text!r}")
    return cols, rows


def board_points(board: tuple[int, int], square_mm: float) -> np.ndarray:
    """Board corners (N,3) in mm, z = 0, in OpenCV's corner order (row by row)."""
    cols, rows = board
    xy = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(np.float64) * square_mm
    return np.column_stack([xy, np.zeros(len(xy))])


def read_image(path: str | Path) -> np.ndarray:
    """An 8-bit grey image from a file, or InputError naming it."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: file not found")
    data = np.fromfile(str(p), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE) if data.size else None
    if img is None:
        raise InputError(f"{p}: not a readable image (BMP, JPEG or PNG)")
    return img


def find_corners(gray: np.ndarray, board: tuple[int, int]) -> np.ndarray | None:
    """Sub-pixel board corners (N,2) in OpenCV order, or None when the board is not found."""
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, corners = cv2.findChessboardCorners(gray, board, flags=flags)
    if not ok:
        return None
    rough = corners.reshape(board[1], board[0], 2)
    gaps = np.concatenate([np.hypot(*np.diff(rough, axis=1).reshape(-1, 2).T),
                           np.hypot(*np.diff(rough, axis=0).reshape(-1, 2).T)])
    # the search window must stay inside the squares next to a corner: on a 160x120 image
    # squares are ~10 px, and a fixed 11x11 window pulls corners towards their neighbours
    half = int(max(2, min(5, 0.4 * float(gaps.min()))))
    corners = cv2.cornerSubPix(gray, corners, (half, half), (-1, -1), _SUBPIX)
    return corners.reshape(-1, 2).astype(np.float64)


def _rms(obj: np.ndarray, img: np.ndarray, rvec: np.ndarray, tvec: np.ndarray,
         K: np.ndarray, dist: np.ndarray) -> float:
    proj, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
    return float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))


def fit(images: Sequence[np.ndarray], board: tuple[int, int], square_mm: float, *,
        names: Sequence[str] | None = None, intrinsics: CameraModel | None = None,
        extrinsic: int = -1, origin_mm: tuple[float, float] | None = (0.0, 0.0),
        rotation_deg: float | None = 0.0,
        frame: str = "rep103") -> tuple[CameraModel, FitReport]:
    """Calibrate from grey board images; `extrinsic` indexes the view lying on the floor.

    `origin_mm`/`rotation_deg` None: the board's place was not measured; the model is
    marked uncalibrated (floor points relative to the board's first corner).
    """
    placed = origin_mm is not None and rotation_deg is not None
    if square_mm <= 0:
        raise InputError(f"--square must be positive, got {square_mm:g}")
    if not images:
        raise InputError("no images given")
    names = list(names) if names is not None else [f"image {i + 1}" for i in range(len(images))]
    sizes = {img.shape[:2] for img in images}
    if len(sizes) > 1:
        raise InputError("all images must have the same size, got "
                         + ", ".join(f"{w}x{h}" for h, w in sorted(sizes)))
    h, w = images[0].shape[:2]
    ext = extrinsic % len(images)
    corners = [find_corners(img, board) for img in images]
    warnings = [f"{n}: board {board[0]}x{board[1]} not found, view skipped"
                for n, c in zip(names, corners, strict=True) if c is None]
    img_pts = corners[ext]
    if img_pts is None:
        raise InputError(f"{names[ext]}: board {board[0]}x{board[1]} not found in the "
                         "extrinsic view (inner corners COLSxROWS; is the whole board visible?)")
    obj = board_points(board, square_mm)
    if intrinsics is not None:
        cam = intrinsics.scaled_to((w, h))
        K, dist = cam.K.copy(), cam.dist.copy()
        views = 1
        rms = float("nan")
    else:
        found = [c for c in corners if c is not None]
        if len(found) < 3:
            raise InputError(f"need at least 3 views with the board found to fit intrinsics "
                             f"(found {len(found)}), or give --intrinsics FILE")
        flags = cv2.CALIB_FIX_K3
        rms, K, dist, _, _ = cv2.calibrateCamera(
            [obj.astype(np.float32)] * len(found), [c.astype(np.float32) for c in found],
            (w, h), None, None, flags=flags)
        dist = dist.ravel()
        views = len(found)
    ok, rvec, tvec = cv2.solvePnP(obj, img_pts, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise InputError(f"{names[ext]}: solvePnP found no board pose")
    R, _ = cv2.Rodrigues(rvec)
    if (-R.T @ tvec.ravel())[2] < 0:
        # the board's z axis points away from the camera: mirror y so that z points up
        obj = obj * np.array([1.0, -1.0, 1.0])
        ok, rvec, tvec = cv2.solvePnP(obj, img_pts, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
        R, _ = cv2.Rodrigues(rvec)
    ext_rms = _rms(obj, img_pts, rvec, tvec, K, dist)
    if intrinsics is not None:
        rms = ext_rms
    if max(rms, ext_rms) > GOOD_RMS_PX:
        warnings.append(f"reprojection error {max(rms, ext_rms):.2f} px is above "
                        f"{GOOD_RMS_PX:g} px: check the board size, focus and the images")
    info = {"rms_px": round(float(rms), 4), "extrinsic_rms_px": round(ext_rms, 4),
            "views": views, "board": f"{board[0]}x{board[1]}", "square_mm": float(square_mm),
            "extrinsic_image": names[ext]}
    origin, turn = (0.0, 0.0), 0.0
    if origin_mm is not None and rotation_deg is not None:
        origin, turn = (float(origin_mm[0]), float(origin_mm[1])), float(rotation_deg)
    model = CameraModel((w, h), K, dist, R, tvec.ravel(), frame,  # type: ignore[arg-type]
                        origin, turn, info, uncalibrated=None if placed else UNPLACED)
    if model.position_mm[2] <= 0:
        raise InputError("the fitted camera is not above the floor; check --origin-mm, "
                         "--rotation-deg and --frame")
    origin_px = (float(img_pts[0, 0]), float(img_pts[0, 1]))
    row_end = img_pts[board[0] - 1]
    checks = []
    for u, v in check_pixels((w, h)):
        p = model.unproject((u, v))
        checks.append((float(u), float(v), *(p if p is not None else (math.nan, math.nan))))
    return model, FitReport(float(rms), ext_rms, views, origin_px, warnings,
                            (float(row_end[0]), float(row_end[1])), checks)
