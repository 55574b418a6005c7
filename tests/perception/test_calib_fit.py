"""Checkerboard calibration on boards rendered through a known camera."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from gridbt.cli.main import main
from gridbt.errors import InputError
from gridbt.perception.calibrate import board_points, find_corners, fit, parse_board
from gridbt.perception.camera import CameraModel, load_default, rot_z

BOARD, SQUARE = (8, 5), 20.0
SIZE = (640, 480)
DIST = np.array([-0.12, 0.05, 0.0005, -0.0008, 0.0])


def true_camera(dist: np.ndarray = DIST) -> CameraModel:
    """The lab camera at 640x480, with some lens distortion."""
    data = load_default().scaled_to(SIZE).to_data()
    data["intrinsics"]["dist"] = list(dist)
    return CameraModel.from_data(data)


def board_texture(ppmm: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """A board image and the board-mm -> texture-pixel matrix (pixel centres at integers)."""
    cols, rows = BOARD
    n = int(SQUARE * ppmm)
    tex = np.full(((rows + 3) * n, (cols + 3) * n), 235, np.uint8)
    for i in range(cols + 1):
        for j in range(rows + 1):
            if (i + j) % 2 == 0:
                tex[(j + 1) * n:(j + 2) * n, (i + 1) * n:(i + 2) * n] = 25
    off = 2 * n - 0.5
    return tex, np.array([[ppmm, 0, off], [0, ppmm, off], [0, 0, 1.0]])


def render_board(cam: CameraModel, R: np.ndarray, t: np.ndarray, rng: np.random.Generator,
                 ss: int = 2) -> np.ndarray:
    """The board plane (P_cam = R·P_board + t) seen through `cam`, with blur and noise."""
    tex, S = board_texture()
    w, h = SIZE
    K = cam.K
    H = K @ np.column_stack([R[:, 0], R[:, 1], t])
    up = np.array([[ss, 0, (ss - 1) / 2], [0, ss, (ss - 1) / 2], [0, 0, 1.0]])
    big = cv2.warpPerspective(tex, up @ H @ np.linalg.inv(S), (w * ss, h * ss),
                              flags=cv2.INTER_LINEAR, borderValue=140)
    img = cv2.resize(big, SIZE, interpolation=cv2.INTER_AREA).astype(np.float32)
    if np.any(cam.dist):
        v, u = np.mgrid[0:h, 0:w].astype(np.float32)
        pts = np.stack([u.ravel(), v.ravel()], 1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9)
        und = cv2.undistortPoints(pts, K, cam.dist, P=K, criteria=crit).reshape(h, w, 2)
        img = cv2.remap(img, und[..., 0], und[..., 1], cv2.INTER_LINEAR, borderValue=140)
    img = cv2.GaussianBlur(img, (0, 0), 0.6) + rng.normal(0, 2.0, img.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


def random_views(cam: CameraModel, rng: np.random.Generator, n: int) -> list:
    """Board poses that keep the whole board well inside the image."""
    obj = board_points(BOARD, SQUARE)
    centre = obj.mean(axis=0)
    views = []
    while len(views) < n:
        R, _ = cv2.Rodrigues(np.radians([rng.uniform(-35, 35), rng.uniform(-35, 35),
                                         rng.uniform(-25, 25)]))
        z = rng.uniform(280, 480)
        t = np.array([rng.uniform(-0.25, 0.25) * z, rng.uniform(-0.2, 0.2) * z, z]) - R @ centre
        pc = obj @ R.T + t
        uv = (pc[:, :2] / pc[:, 2:]) * np.diag(cam.K)[:2] + cam.K[:2, 2]
        if uv.min() > 25 and (uv[:, 0] < SIZE[0] - 25).all() and (uv[:, 1] < SIZE[1] - 25).all():
            views.append((R, t))
    return views


def measured_placement(cam: CameraModel, corners: np.ndarray) -> tuple[tuple, float]:
    """What the operator measures: where the first detected corner lies (right_forward frame,
    mm) and how the board's x axis is turned; taken here from the true camera's geometry."""
    obj = board_points(BOARD, SQUARE)
    pc = obj @ cam.R.T + cam.T
    x, y = pc[:, 0] / pc[:, 2], pc[:, 1] / pc[:, 2]
    from gridbt.perception.camera import _distort

    xd, yd = _distort(x, y, cam._d8)
    uv = np.column_stack([cam.K[0, 0] * xd + cam.K[0, 2], cam.K[1, 1] * yd + cam.K[1, 2]])
    i0 = int(np.argmin(np.hypot(*(uv - corners[0]).T)))
    i1 = int(np.argmin(np.hypot(*(uv - corners[1]).T)))
    to_frame = rot_z(-cam.pattern_rotation_deg)[:2, :2]
    origin = to_frame @ obj[i0, :2] + np.array(cam.pattern_origin_mm)
    axis = to_frame @ (obj[i1, :2] - obj[i0, :2])
    return tuple(origin), -math.degrees(math.atan2(axis[1], axis[0]))


def floor_points(cam: CameraModel) -> np.ndarray:
    uv = np.stack(np.meshgrid(np.linspace(20, 620, 12), np.linspace(100, 470, 10)), -1)
    pts = cam.unproject_many(uv.reshape(-1, 2))
    return pts[np.isfinite(pts[:, 0])]


@pytest.fixture(scope="module")
def scene():
    cam = true_camera()
    rng = np.random.default_rng(0)
    views = [render_board(cam, R, t, rng) for R, t in random_views(cam, rng, 8)]
    floor = render_board(cam, cam.R, cam.T, rng)
    return cam, views, floor


def test_fit_reprojects_floor_points_within_half_a_pixel(scene):
    cam, views, floor = scene
    corners = find_corners(floor, BOARD)
    assert corners is not None
    origin, rotation = measured_placement(cam, corners)
    model, report = fit(views + [floor], BOARD, SQUARE, origin_mm=origin,
                        rotation_deg=rotation, frame="right_forward")
    assert report.rms_px < 0.5 and report.extrinsic_rms_px < 0.5 and not report.warnings
    assert report.views == 9
    pts = floor_points(cam)
    assert len(pts) > 80
    err = np.hypot(*(model.project_many(pts) - cam.project_many(pts)).T)
    assert err.max() < 0.5, f"worst floor reprojection {err.max():.2f} px"
    assert np.allclose(model.K, cam.K, rtol=0.01, atol=2.0)
    assert np.allclose(model.position_mm, cam.position_mm, atol=3.0)


def test_fit_with_given_intrinsics_uses_one_view(scene, tmp_path):
    cam, _, floor = scene
    origin, rotation = measured_placement(cam, find_corners(floor, BOARD))
    model, report = fit([floor], BOARD, SQUARE, intrinsics=cam, origin_mm=origin,
                        rotation_deg=rotation, frame="right_forward")
    assert report.views == 1
    pts = floor_points(cam)
    err = np.hypot(*(model.project_many(pts) - cam.project_many(pts)).T)
    assert err.max() < 0.5
    out = tmp_path / "fit.yaml"
    model.save(out)
    again = CameraModel.load(out)
    assert again.fit["views"] == 1
    assert np.allclose(again.project_many(pts), model.project_many(pts), atol=1e-6)


def test_fit_errors(scene):
    cam, views, floor = scene
    with pytest.raises(InputError, match="at least 3 views"):
        fit([floor], BOARD, SQUARE)
    blank = np.full_like(floor, 128)
    with pytest.raises(InputError, match="not found in the extrinsic view"):
        fit(views + [blank], BOARD, SQUARE)
    with pytest.raises(InputError, match="same size"):
        fit([floor, floor[:100]], BOARD, SQUARE)
    with pytest.raises(InputError, match="--square"):
        fit([floor], BOARD, 0.0)
    _, report = fit(views[:3] + [blank] + [floor], BOARD, SQUARE, intrinsics=None,
                    origin_mm=(0, 0), rotation_deg=0)
    assert any("not found" in w for w in report.warnings)


def test_bad_views_warn_above_one_pixel(scene):
    cam, views, floor = scene
    # a wrong square size does not change the reprojection error of a planar fit, but
    # intrinsics from another camera do: the floor view no longer fits
    other = CameraModel.from_data({**cam.to_data(), "intrinsics": {
        "K": (cam.K * np.array([[1.3, 1, 1], [1, 1.3, 1], [1, 1, 1]])).tolist(), "dist": []}})
    _, report = fit([floor], BOARD, SQUARE, intrinsics=other)
    assert report.extrinsic_rms_px > 1.0
    assert any("above 1 px" in w for w in report.warnings)


def test_parse_board():
    assert parse_board("9x6") == (9, 6) and parse_board("9X6") == (9, 6)
    for bad in ("9", "ax6", "1x6", "9x6x2"):
        with pytest.raises(InputError, match="--board"):
            parse_board(bad)


def test_calib_fit_command(scene, tmp_path, capsys):
    cam, views, floor = scene
    paths = []
    for i, img in enumerate(views[:5] + [floor]):
        p = tmp_path / f"v{i}.png"
        cv2.imwrite(str(p), img)
        paths.append(str(p))
    origin, rotation = measured_placement(cam, find_corners(floor, BOARD))
    out = tmp_path / "cam.yaml"
    code = main(["calib", "fit", *paths, "--board", "8x5", "--square", "20",
                 "--origin-mm", str(origin[0]), str(origin[1]), "--rotation-deg", str(rotation),
                 "--frame", "right_forward", "-o", str(out)])
    text = capsys.readouterr().out
    assert code == 0 and "RMS reprojection error" in text and out.is_file()
    model = CameraModel.load(out)
    pts = floor_points(cam)
    assert np.hypot(*(model.project_many(pts) - cam.project_many(pts)).T).max() < 0.5
    intr = tmp_path / "intr.yaml"
    cam.save(intr)
    code = main(["calib", "fit", paths[-1], "--board", "8x5", "--square", "20",
                 "--intrinsics", str(intr), "-o", str(tmp_path / "b.yaml"), "--json",
                 "--origin-unknown"])
    assert code == 0 and '"views": 1' in capsys.readouterr().out
    assert CameraModel.load(tmp_path / "b.yaml").uncalibrated
    place = ["--origin-mm", "0", "0", "--rotation-deg", "0"]
    assert main(["calib", "fit", paths[0], "--board", "8x5", "--square", "20", *place,
                 "-o", str(tmp_path / "c.yaml")]) == 2
    assert "at least 3 views" in capsys.readouterr().err
    assert main(["calib", "fit", str(tmp_path / "none.png"), "--board", "8x5", "--square",
                 "20", *place, "-o", str(tmp_path / "c.yaml")]) == 2
    assert main(["calib", "fit", paths[0], "--board", "eight", "--square", "20", *place,
                 "-o", str(tmp_path / "c.yaml")]) == 2
