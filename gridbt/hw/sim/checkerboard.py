"""Checkerboard views rendered through a camera model: rehearse and test `gridbt calib fit`.

`gridbt calib synth` writes the images a calibration session produces (the board held in
front of the camera at several angles, then lying on the floor) for a known camera, so
the procedure in docs/calibration.md can be tried, and is tested, without a camera. The
board is a printed checkerboard with a white margin: `cols`×`rows` inner corners (the
numbers OpenCV is given), squares of `square_mm`. Its frame: origin at inner corner
(0, 0), x along a row of corners, y along a column, z out of the paper.

Rendering is ray casting: every (super-sampled) pixel's ray, lens distortion included,
is cut with the board's plane; samples off the paper show the tiled floor of
gridbt.hw.sim.render (the floor view) or a plain grey wall (the hand-held views).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from gridbt.hw.interfaces import Pose
from gridbt.hw.sim.render import render_view
from gridbt.perception.camera import CameraModel, rot_z

_PAPER = 228.0   # white squares and the margin
_INK = 28.0      # black squares
_WALL = 128.0    # behind a hand-held board


@dataclass(frozen=True)
class Board:
    """A printed checkerboard: inner corners per row and per column, square size in mm."""

    cols: int
    rows: int
    square_mm: float
    margin_squares: float = 1.0   # white paper around the squares

    def corners(self) -> np.ndarray:
        """Inner corners (N,3) in the board frame, row by row (x fastest), mm."""
        xy = np.mgrid[0:self.cols, 0:self.rows].T.reshape(-1, 2).astype(float) * self.square_mm
        return np.column_stack([xy, np.zeros(len(xy))])

    def shade(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grey level and paper mask at board points (mm): squares, margin, nothing else."""
        s = self.square_mm
        i, j = np.floor(x / s), np.floor(y / s)
        squares = (i >= -1) & (i <= self.cols - 1) & (j >= -1) & (j <= self.rows - 1)
        m = self.margin_squares * s
        paper = ((x >= -s - m) & (x <= self.cols * s + m)
                 & (y >= -s - m) & (y <= self.rows * s + m))
        black = squares & ((i + j) % 2 == 0)
        return np.where(black, _INK, _PAPER), paper


def floor_pose(camera: CameraModel, origin_mm: tuple[float, float],
               rotation_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) with P_cam = R·P_board + t for a board lying flat on the floor.

    The placement is the calibration file's convention in the robot frame (x forward,
    y left): P_board = Rz(rotation)·(P_robot − origin); the board's z points up.
    """
    R_rc, t_rc = camera.robot_to_camera
    to_robot = rot_z(-rotation_deg)
    origin = np.array([origin_mm[0], origin_mm[1], 0.0])
    return R_rc @ to_robot, R_rc @ origin + t_rc


def render_board(camera: CameraModel, board: Board, R: np.ndarray, t: np.ndarray, *,
                 background: np.ndarray | None = None, supersample: int = 4,
                 blur_px: float = 0.5, noise_std: float = 2.0,
                 rng: np.random.Generator | None = None) -> np.ndarray:
    """The board at pose (R, t) (P_cam = R·P_board + t, mm) as the camera sees it: HxWx3 BGR.

    `background` (HxWx3) shows where no paper is; default a plain grey wall.
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    s = max(1, int(supersample))
    h, w = camera.height, camera.width
    R_rc, _ = camera.robot_to_camera
    rays = camera.pixel_grid(s)["rays"].reshape(-1, 3) @ R_rc.T     # camera frame
    n = R[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = float(n @ t) / (rays @ n)
    hit = np.isfinite(lam) & (lam > 0)
    p = (lam[:, None] * rays - t) @ R                                  # board frame
    grey, paper = board.shade(p[:, 0], p[:, 1])
    paper &= hit
    # the samples' grey and paper coverage, averaged down to output pixels
    grey = np.where(paper, grey, 0.0).reshape(h, s, w, s).mean(axis=(1, 3))
    cover = paper.reshape(h, s, w, s).mean(axis=(1, 3))
    if background is None:
        background = np.full((h, w, 3), _WALL, np.float32)
    img = background.astype(np.float32) * (1.0 - cover)[..., None] + grey[..., None]
    if blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), float(blur_px))
    if noise_std > 0:
        img = img + rng.normal(0.0, noise_std, img.shape).astype(np.float32)
    result: np.ndarray = np.clip(img, 0, 255).astype(np.uint8)
    return result


def render_floor_view(camera: CameraModel, board: Board, origin_mm: tuple[float, float],
                      rotation_deg: float, rng: np.random.Generator | None = None,
                      ) -> np.ndarray:
    """The board lying on the tiled floor in front of the robot, placed as in the file."""
    floor = render_view(camera, Pose(0.0, 0.0, 0.0), supersample=2)
    R, t = floor_pose(camera, origin_mm, rotation_deg)
    return render_board(camera, board, R, t, background=floor, rng=rng)


def visible(camera: CameraModel, board: Board, R: np.ndarray, t: np.ndarray,
            margin_px: float) -> bool:
    """Every square of the board (corners and outer squares) in the image, `margin_px` in."""
    s = board.square_mm
    outer = np.array([[-s, -s, 0], [board.cols * s, -s, 0], [-s, board.rows * s, 0],
                      [board.cols * s, board.rows * s, 0]], float)
    pts = np.vstack([board.corners(), outer])
    cam = pts @ R.T + t
    if np.any(cam[:, 2] <= 1.0):
        return False
    R_rc, t_rc = camera.robot_to_camera
    uv = camera.project_many((cam - t_rc) @ R_rc)                        # robot frame
    return bool(np.all(np.isfinite(uv)) and uv[:, 0].min() >= margin_px
                and uv[:, 1].min() >= margin_px
                and uv[:, 0].max() <= camera.width - 1 - margin_px
                and uv[:, 1].max() <= camera.height - 1 - margin_px)


def hand_held_poses(camera: CameraModel, board: Board, count: int,
                    rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    """Board poses like a person holding it in front of the camera: tilted up to 35°,
    turned up to 25°, at distances that fill a good part of the image, all squares seen."""
    R_rc, _ = camera.robot_to_camera
    centre = board.corners().mean(axis=0)
    f = float(camera.K[0, 0])
    span = math.hypot(board.cols + 1, board.rows + 1) * board.square_mm
    near = span * f / (0.9 * camera.width)          # the board about fills the width
    poses: list[tuple[np.ndarray, np.ndarray]] = []
    for _ in range(200 * count):
        if len(poses) == count:
            break
        tilt = np.radians([rng.uniform(-35, 35), rng.uniform(-35, 35), rng.uniform(-25, 25)])
        R, _ = cv2.Rodrigues(tilt)
        z = rng.uniform(near, 1.8 * near)
        t = np.array([rng.uniform(-0.2, 0.2) * z, rng.uniform(-0.15, 0.15) * z, z]) - R @ centre
        if visible(camera, board, R, t, 3.0):
            poses.append((R, t))
    if len(poses) < count:
        raise ValueError(f"could not place {count} views of the board in the image")
    return poses


@dataclass
class Session:
    """What `gridbt calib synth` wrote, and where the floor board's outer corners lie."""

    views: list[str]
    floor: str
    origin_mm: tuple[float, float]
    rotation_deg: float
    corner_px: list[tuple[float, float]]   # the four outer inner-corners in floor.png
    corner_mm: list[tuple[float, float]]   # and where they lie (robot frame, x fwd, y left)

    def to_json(self) -> dict:
        return {"views": self.views, "floor": self.floor,
                "corners": [{"u": round(u, 2), "v": round(v, 2), "x_mm": round(x, 1),
                             "y_mm": round(y, 1)}
                            for (u, v), (x, y) in zip(self.corner_px, self.corner_mm,
                                                      strict=True)]}


def centred_placement(camera: CameraModel, board: Board) -> tuple[tuple[float, float], float]:
    """A placement (origin, rotation) with the board's rows across the view, as near the robot
    as it is wholly seen, centred left to right: how one lays a board in front of a robot."""
    half_x = (board.rows - 1) * board.square_mm / 2   # the board's y runs backwards
    half_y = (board.cols - 1) * board.square_mm / 2   # its x (the rows) runs to the left
    placement = None
    for frac in np.linspace(0.85, 0.3, 23):
        target = camera.unproject((camera.width / 2 - 0.5, frac * camera.height))
        if target is None:
            continue
        placement = (target[0] + half_x, target[1] - half_y), -90.0
        if visible(camera, board, *floor_pose(camera, *placement), 1.0):
            return placement
    if placement is None:
        raise ValueError("the camera does not see the floor")
    return placement


def synth_session(camera: CameraModel, cols: int, rows: int, square_mm: float, views: int,
                  folder: str, placement: tuple[tuple[float, float], float] | None = None,
                  seed: int = 0) -> Session:
    """Write view01.png… (hand-held) and floor.png (on the floor) for `camera` into folder."""
    import os

    from gridbt.errors import InputError

    board = Board(cols, rows, square_mm)
    origin, rotation = placement or centred_placement(camera, board)
    R, t = floor_pose(camera, origin, rotation)
    if not visible(camera, board, R, t, 0.0):
        raise InputError(f"calib synth: the {cols}x{rows} board of {square_mm:g} mm squares "
                         f"placed at {origin[0]:.0f}, {origin[1]:.0f} mm, {rotation:g}° is not "
                         "wholly in view; use smaller squares or another placement")
    rng = np.random.default_rng(seed)
    try:
        poses = hand_held_poses(camera, board, views, rng)
    except ValueError:
        raise InputError(f"calib synth: a {cols}x{rows} board of {square_mm:g} mm squares "
                         f"does not fit the {camera.width}x{camera.height} view") from None
    os.makedirs(folder, exist_ok=True)
    names = []
    for i, (Rv, tv) in enumerate(poses, 1):
        names.append(os.path.join(folder, f"view{i:02d}.png"))
        _write(names[-1], render_board(camera, board, Rv, tv, rng=rng))
    floor = os.path.join(folder, "floor.png")
    _write(floor, render_floor_view(camera, board, origin, rotation, rng))
    s = board.square_mm
    ends = np.array([[0, 0, 0], [(cols - 1) * s, 0, 0], [0, (rows - 1) * s, 0],
                     [(cols - 1) * s, (rows - 1) * s, 0]], float)
    R_rc, t_rc = camera.robot_to_camera
    robot = ((ends @ R.T + t) - t_rc) @ R_rc
    px = camera.project_many(robot)
    return Session(names, floor, origin, rotation,
                   [(float(u), float(v)) for u, v in px],
                   [(float(x), float(y)) for x, y, _ in robot])


def _write(path: str, image: np.ndarray) -> None:
    from gridbt.errors import InputError

    if not cv2.imwrite(path, image):
        raise InputError(f"{path}: cannot write")
