"""Floor renderer: tape where the camera model says, floor fixed in the world, options."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from gridbt.hw.interfaces import Pose
from gridbt.hw.sim.render import FloorSpec, render_view
from gridbt.perception.camera import load_default

CAM = load_default()
NORTH = np.array([[[0.0, -3000.0], [0.0, 3000.0]]])   # one tape along the world y axis


def cr(img: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)[..., 1].astype(float)


def test_shape_and_dtype():
    img = render_view(CAM, Pose(0, 0, 90), FloorSpec(), NORTH)
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    big = render_view(CAM.scaled_to((640, 480)), Pose(0, 0, 90), FloorSpec(), NORTH)
    assert big.shape == (480, 640, 3)


@pytest.mark.parametrize("pose", [Pose(0, 0, 90), Pose(60, 100, 95), Pose(-80, 0, 80)])
def test_tape_is_rendered_where_the_camera_projects_it(pose):
    img = render_view(CAM, pose, FloorSpec(gloss=0.0), NORTH)
    red = cr(img) > 174
    c, s = np.cos(np.radians(pose.phi_deg)), np.sin(np.radians(pose.phi_deg))
    for row in (35, 55, 90):
        xr, yr = CAM.unproject((80, row))
        # the world point of the tape at this row's distance ahead -> robot frame -> pixel
        wy = pose.y + s * xr
        t = np.array([0.0 - pose.x, wy - pose.y])
        p = (c * t[0] + s * t[1], -s * t[0] + c * t[1])
        u, v = CAM.project(p)
        cols = np.flatnonzero(red[int(round(v))])
        assert len(cols) > 0
        assert abs(cols.mean() - u) < 1.5


def test_floor_is_fixed_in_the_world():
    floor = FloorSpec(gloss=0.0)
    a = render_view(CAM, Pose(0, 0, 90), floor, None)
    b = render_view(CAM, Pose(0, 0, 90), floor, None)
    assert np.array_equal(a, b)
    # move the robot 200 mm forward: the floor seen at 540 mm now appears at 340 mm
    c = render_view(CAM, Pose(0, 200, 90), floor, None, supersample=2)
    a2 = render_view(CAM, Pose(0, 0, 90), floor, None, supersample=2)
    uv_far = CAM.project((540.0, 0.0))
    uv_near = CAM.project((340.0, 0.0))
    pa = cv2.getRectSubPix(a2, (9, 5), uv_far).astype(float)
    pc = cv2.getRectSubPix(c, (9, 5), uv_near).astype(float)
    assert np.abs(pa.mean() - pc.mean()) < 12
    other = render_view(CAM, Pose(0, 0, 90), FloorSpec(gloss=0.0, seed=7), None)
    assert not np.array_equal(a, other)


def test_no_tape_means_no_red():
    img = render_view(CAM, Pose(10, 20, 33), FloorSpec(), None, noise_std=3,
                      rng=np.random.default_rng(1))
    assert (cr(img) > 160).sum() == 0


def test_options_change_the_image():
    rng = np.random.default_rng(3)
    plain = render_view(CAM, Pose(0, 0, 90), FloorSpec(), NORTH).astype(float)
    noisy = render_view(CAM, Pose(0, 0, 90), FloorSpec(), NORTH, noise_std=5, rng=rng)
    assert 3 < np.std(noisy - plain) < 7
    dark = render_view(CAM, Pose(0, 0, 90), FloorSpec(), NORTH, brightness=0.5)
    assert dark.mean() == pytest.approx(plain.mean() * 0.5, rel=0.05)
    glare = render_view(CAM, Pose(0, 0, 90), FloorSpec(), NORTH, glare=[(40, 40, 15, 0.8)])
    assert glare[40, 40].mean() > plain[40, 40].mean() + 50
    assert np.abs(glare[110, 150].astype(float) - plain[110, 150]).max() < 2
    blurred = render_view(CAM, Pose(0, 0, 90), FloorSpec(), NORTH, blur_px=1.5)
    assert np.std(np.diff(blurred.astype(float), axis=1)) < np.std(np.diff(plain, axis=1))
    covered = render_view(CAM, Pose(0, 0, 90), FloorSpec(), NORTH, covered=True)
    assert covered.max() < 30
    jpeg = render_view(CAM, Pose(0, 0, 90), FloorSpec(), NORTH, jpeg_quality=60)
    assert jpeg.shape == plain.shape
    assert len(render_view(CAM, Pose(0, 0, 90), FloorSpec(), NORTH, glare=3)) == 120


def test_gaps_and_obstacles_remove_tape():
    gap = [[-50.0, 400.0], [50.0, 400.0], [50.0, 700.0], [-50.0, 700.0]]
    full = cr(render_view(CAM, Pose(0, 0, 90), FloorSpec(), NORTH)) > 174
    holed = cr(render_view(CAM, Pose(0, 0, 90), FloorSpec(), NORTH, gaps=[gap])) > 174
    row = int(round(CAM.project((540.0, 0.0))[1]))
    assert full[row].any() and not holed[row].any()
    assert holed[100].any()
    seg_gap = [[0.0, 300.0], [0.0, 800.0]]
    holed2 = cr(render_view(CAM, Pose(0, 0, 90), FloorSpec(), NORTH, gaps=[seg_gap])) > 174
    assert not holed2[row].any()
    blocked = render_view(CAM, Pose(0, 0, 90), FloorSpec(), NORTH,
                          obstacles=[(0.0, 540.0, 80.0)])
    assert not (cr(blocked)[row] > 174).any()


def test_sky_renders_as_wall():
    from gridbt.perception.camera import CameraModel

    cam = CameraModel.from_mount((160, 120), CAM.K, (50, 0, 140), pitch_deg=3.0)
    floor = FloorSpec()
    img = render_view(cam, Pose(0, 0, 0), floor, None)
    assert np.allclose(img[0, 80], floor.wall_bgr, atol=1)
