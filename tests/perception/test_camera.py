"""CameraModel: the lab calibration, project/unproject round trips, scaling, load errors."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from gridbt.errors import ConfigError
from gridbt.perception.camera import CameraModel, default_calibration_path, load_default

ROOT = Path(__file__).resolve().parents[2]
K160 = [[176.1769, 0.0, 79.5], [0.0, 173.4693, 59.5], [0.0, 0.0, 1.0]]


def lab_data() -> dict:
    return yaml.safe_load(default_calibration_path().read_text())


def visible_floor_points(cam: CameraModel, n: int = 15) -> np.ndarray:
    u = np.linspace(0, cam.width - 1, n)
    v = np.linspace(0, cam.height - 1, n)
    uv = np.stack(np.meshgrid(u, v), axis=-1).reshape(-1, 2)
    pts = cam.unproject_many(uv)
    return pts[np.isfinite(pts[:, 0])]


def test_lab_rows_see_540_and_390_mm_ahead():
    cam = load_default()
    assert cam.resolution == (160, 120)
    x35, y35 = cam.unproject((80, 35))
    x55, y55 = cam.unproject((80, 55))
    assert abs(x35 - 540) <= 10 and abs(x55 - 390) <= 10
    assert abs(y35) < 40 and abs(y55) < 40
    assert 120 < cam.position_mm[2] < 150   # ~136 mm above the floor


def test_calib_symlink_is_the_package_file():
    link = ROOT / "calib" / "axis207w_160x120.yaml"
    assert link.is_symlink()
    assert link.resolve() == default_calibration_path()


def test_frame_conversion_right_forward_vs_rep103():
    data = lab_data()
    rep = copy.deepcopy(data)
    rep["pattern_in_robot"] = {"frame": "rep103", "origin_mm": [427.9, 62.7],
                               "rotation_deg": 180.0}
    a, b = CameraModel.from_data(data), CameraModel.from_data(rep)
    # the same set-up in the two frames: origin x_fwd = y_orig, y_left = -x_orig; the
    # right_forward axes are the rep103 axes turned by -90°, so 90° there is 180° here
    for uv in [(80, 35), (10, 100), (150, 20)]:
        assert np.allclose(a.unproject(uv), b.unproject(uv), atol=1e-9)


@pytest.mark.parametrize("dist", [(), (-0.25, 0.08, 0.001, -0.0015, -0.01)])
def test_project_unproject_round_trip_within_0_1_mm(dist):
    data = lab_data()
    data["intrinsics"]["dist"] = list(dist)
    cam = CameraModel.from_data(data)
    pts = visible_floor_points(cam)
    assert len(pts) > 100
    uv = cam.project_many(pts)
    back = cam.unproject_many(uv)
    assert np.max(np.hypot(*(back - pts).T)) < 0.1
    for p in pts[::17]:
        u, v = cam.project(p)
        assert np.allclose(cam.unproject((u, v)), p, atol=0.1)


def test_distortion_changes_pixels_consistently():
    data = lab_data()
    data["intrinsics"]["dist"] = [-0.3, 0.1, 0.0, 0.0]
    cam, plain = CameraModel.from_data(data), load_default()
    p = (500.0, 150.0)
    assert np.hypot(*np.subtract(cam.project(p), plain.project(p))) > 1.0
    assert np.allclose(cam.unproject(cam.project(p)), p, atol=1e-6)


def test_pinhole_no_pixel_offsets():
    cam = load_default()
    R, t = cam.robot_to_camera
    p = np.array([450.0, 30.0, 0.0])
    pc = R @ p + t
    expect = np.array(K160) @ (pc / pc[2])
    assert np.allclose(cam.project(p[:2]), expect[:2], atol=1e-9)


def test_scaled_to_keeps_the_floor_geometry():
    cam = load_default()
    big = cam.scaled_to((640, 480))
    assert big.K[0, 2] == pytest.approx((79.5 + 0.5) * 4 - 0.5)
    assert big.K[0, 0] == pytest.approx(176.1769 * 4)
    for u, v in [(80, 35), (3, 110), (150, 10)]:
        a = cam.unproject((u, v))
        b = big.unproject(((u + 0.5) * 4 - 0.5, (v + 0.5) * 4 - 0.5))
        assert np.allclose(a, b, atol=1e-6)
    assert cam.scaled_to((160, 120)) is cam
    spec_480 = cam.scaled_to((480, 360))
    assert spec_480.K[0, 2] == pytest.approx(239.5) and spec_480.K[1, 1] == pytest.approx(520.4079)


def test_sky_pixels_have_no_floor_point():
    cam = CameraModel.from_mount((160, 120), K160, (50, 0, 140), pitch_deg=5.0)
    assert cam.unproject((80, 0)) is None          # above the horizon
    assert cam.unproject((80, 119)) is not None
    pts = cam.unproject_many(np.array([[80, 0], [80, 119]]))
    assert np.isnan(pts[0]).all() and np.isfinite(pts[1]).all()
    assert cam.project((-500.0, 0.0)) is None      # behind the camera


def test_from_mount_looks_where_it_should():
    cam = CameraModel.from_mount((160, 120), K160, (0, 0, 100), pitch_deg=45.0)
    assert np.allclose(cam.unproject((79.5, 59.5)), (100.0, 0.0), atol=1e-9)
    u, _ = cam.project((100.0, 20.0))
    assert u < 79.5                                # left in the robot is left in the image


def test_save_and_load_round_trip(tmp_path):
    cam = load_default()
    out = tmp_path / "c.yaml"
    cam.save(out)
    again = CameraModel.load(out)
    assert np.allclose(again.unproject((80, 35)), cam.unproject((80, 35)))


def _bad(tmp_path, mutate) -> str:
    data = lab_data()
    mutate(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as exc:
        CameraModel.load(path)
    text = str(exc.value)
    assert str(path) in text and "\n" not in text
    return text


def test_load_errors_are_one_line(tmp_path):
    def skew_r(d):
        d["extrinsics"]["R"][0][0] += 0.01

    def flip_r(d):
        d["extrinsics"]["R"] = [[1, 0, 0], [0, 1, 0], [0, 0, -1]]

    assert "extrinsics.R" in _bad(tmp_path, skew_r)
    assert "extrinsics.R" in _bad(tmp_path, flip_r)
    assert "intrinsics.K" in _bad(tmp_path, lambda d: d["intrinsics"].update(K=[[1, 2], [3, 4]]))
    assert "intrinsics.dist" in _bad(tmp_path, lambda d: d["intrinsics"].update(dist=[1, 2, 3]))
    assert "pattern_in_robot" in _bad(tmp_path, lambda d: d.pop("pattern_in_robot"))
    assert "frame" in _bad(tmp_path, lambda d: d["pattern_in_robot"].update(frame="ned"))
    assert "colour" in _bad(tmp_path, lambda d: d.update(colour=1))
    assert "resolution" in _bad(tmp_path, lambda d: d.update(resolution=[160, 0]))

    def below(d):
        d["extrinsics"]["T"][2] = -395.0
        d["extrinsics"]["R"] = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]

    assert "floor" in _bad(tmp_path, below)


def test_missing_and_garbage_files(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        CameraModel.load(tmp_path / "nope.yaml")
    p = tmp_path / "g.yaml"
    p.write_text("resolution: [160, 120\n")
    with pytest.raises(ConfigError, match="YAML"):
        CameraModel.load(p)


try:
    from hypothesis import given, settings
    from hypothesis import strategies as st
except ImportError:  # pragma: no cover - hypothesis is a test extra
    given = None

if given is not None:
    @settings(max_examples=60, deadline=None)
    @given(height=st.floats(60, 600), pitch=st.floats(10, 80), yaw=st.floats(-30, 30),
           k1=st.floats(-0.3, 0.1), k2=st.floats(-0.05, 0.1), p=st.floats(-0.002, 0.002),
           u=st.floats(0, 159), v=st.floats(0, 119))
    def test_round_trip_property(height, pitch, yaw, k1, k2, p, u, v):
        cam = CameraModel.from_mount((160, 120), K160, (40.0, -10.0, height), pitch, yaw,
                                     dist=(k1, k2, p, -p, 0.0))
        floor = cam.unproject((u, v))
        if floor is None:
            return
        if np.hypot(floor[0] - 40.0, floor[1] + 10.0) > 50 * height:
            return                      # near the horizon: a pixel spans metres of floor
        uv = cam.project(floor)
        assert uv is not None and np.hypot(uv[0] - u, uv[1] - v) < 1e-6
        assert np.allclose(cam.unproject(uv), floor, atol=0.1)
