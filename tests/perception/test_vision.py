"""Tape detection on rendered frames with known ground truth (offset, heading, crossing)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from gridbt.config import schema
from gridbt.errors import ConfigError, InputError
from gridbt.hw.interfaces import Pose
from gridbt.hw.sim.render import FloorSpec, render_view
from gridbt.perception.camera import load_default
from gridbt.perception.detector import LineObservation, VisionConfig, detect_line, masks

CAM = load_default()
NORTH = np.array([[[0.0, -4000.0], [0.0, 4000.0]]])   # the followed tape: world x = 0


def place(offset: float, heading: float, along: float = 0.0) -> Pose:
    """Robot pose that sees the tape (world x = 0, running north) at `offset` (left +) and
    `heading` (tape direction relative to robot forward, CCW +)."""
    return Pose(offset, along, 90.0 - heading)


def in_view(offset: float, heading: float, margin: float = 8.0) -> bool:
    """Both look-ahead rows see the whole tape (the test only asks for what is visible)."""
    h = math.radians(heading)
    for v in (35, 55):
        x, _ = CAM.unproject((80, v))
        u, _ = CAM.project((x, offset / math.cos(h) + x * math.tan(h)))
        if not margin <= u <= CAM.width - 1 - margin:
            return False
    return True


def frame(pose: Pose, rng: np.random.Generator, segs=NORTH, **kw) -> np.ndarray:
    # new tape in even light: the detector's own accuracy (the simulator's lab day wears
    # the tape and lights the room unevenly; tests/hw/test_sim_honest.py)
    floor = FloorSpec(seed=int(rng.integers(0, 1000)), tape_fade=0.0,
                      light_gradient_per_m=(0.0, 0.0))
    return render_view(CAM, pose, floor, segs, rng=rng, **kw)


@pytest.mark.parametrize("offset,heading", [(-100, 0), (100, 0), (0, -20), (0, 20), (0, 0),
                                            (-100, 20), (100, -20), (60, 12), (-60, -12)])
def test_offset_and_heading_at_the_extremes(offset, heading):
    rng = np.random.default_rng(abs(offset) + abs(heading))
    assert in_view(offset, heading, margin=2)
    obs = detect_line(frame(place(offset, heading), rng, noise_std=3, blur_px=0.6), CAM)
    assert not obs.lost, obs.reason
    assert abs(obs.offset_mm - offset) <= 5.0
    assert abs(obs.heading_deg - heading) <= 2.0
    assert obs.quality > 0.5
    assert len(obs.points_px) == 2 and len(obs.points_mm) == 2
    assert obs.points_mm[0][0] > obs.points_mm[1][0]          # far row first


def test_random_frames_with_noise_blur_glare_and_brightness():
    rng = np.random.default_rng(2026)
    errors, lost, n = [], 0, 0
    while n < 150:
        offset, heading = rng.uniform(-100, 100), rng.uniform(-20, 20)
        if not in_view(offset, heading):
            continue
        n += 1
        glare = [(rng.uniform(0, 160), rng.uniform(0, 120), rng.uniform(6, 30),
                  rng.uniform(0.1, 0.6)) for _ in range(int(rng.integers(0, 3)))]
        img = frame(place(offset, heading, rng.uniform(-1000, 1000)), rng,
                    noise_std=rng.uniform(0, 6), blur_px=rng.uniform(0, 1.2),
                    brightness=rng.uniform(0.7, 1.4), glare=glare)
        obs = detect_line(img, CAM)
        if obs.lost:
            lost += 1
            continue
        errors.append((abs(obs.offset_mm - offset), abs(obs.heading_deg - heading)))
    err = np.array(errors)
    assert lost <= 5, f"{lost} of {n} frames lost"
    assert err[:, 0].max() <= 5.0, f"worst offset error {err[:, 0].max():.2f} mm"
    assert err[:, 1].max() <= 2.0, f"worst heading error {err[:, 1].max():.2f} deg"


def test_jpeg_frames_like_the_camera_sends():
    rng = np.random.default_rng(21)
    for q in (50, 70, 90):
        for offset, heading in ((-70.0, 6.0), (0.0, -15.0), (80.0, 0.0)):
            img = frame(place(offset, heading), rng, noise_std=3, blur_px=0.5, jpeg_quality=q)
            obs = detect_line(img, CAM)
            assert not obs.lost, (q, obs.reason)
            assert abs(obs.offset_mm - offset) <= 5.0 and abs(obs.heading_deg - heading) <= 2.0


@pytest.mark.parametrize("threshold,tolerance_mm", [(174.0, 5.0), ("auto", 10.0)])
def test_strong_glare_loses_the_line_rather_than_misplacing_it(threshold, tolerance_mm):
    """Glare washes out one edge of the tape; the detector either places the line well or
    says it is lost. At the fixed threshold the glare logic keeps every line within 5 mm;
    Otsu's lower threshold keeps a little of the washed-out edge (worst seen: 8.5 mm)."""
    rng = np.random.default_rng(7)
    lost = 0
    cfg = VisionConfig(threshold=threshold)
    for _ in range(120):
        offset, heading = rng.uniform(-80, 80), rng.uniform(-12, 12)
        if not in_view(offset, heading):
            continue
        glare = [(rng.uniform(20, 140), rng.uniform(25, 65), rng.uniform(8, 25),
                  rng.uniform(0.6, 1.0))]
        obs = detect_line(frame(place(offset, heading), rng, noise_std=3, glare=glare), CAM,
                          cfg)
        if obs.lost:
            lost += 1
            assert obs.reason
        else:
            assert abs(obs.offset_mm - offset) <= tolerance_mm
            assert abs(obs.heading_deg - heading) <= 2.0
    assert lost > 0


@pytest.mark.parametrize("ahead", [300, 400, 500, 600])
@pytest.mark.parametrize("heading", [-12, 0, 12])
def test_crossing_300_to_600_mm_ahead_is_reported(ahead, heading):
    rng = np.random.default_rng(ahead + heading)
    pose = place(20.0, heading)
    # a crossing tape along world y = Y whose junction with the followed tape is `ahead`
    # in front of the robot (robot x)
    h = math.radians(pose.phi_deg)
    c, s = math.cos(h), math.sin(h)
    # junction (0, Y): robot x = c * (0 - x0) + s * (Y - y0)  =>  Y = y0 + (ahead + c x0) / s
    y_world = pose.y + (ahead + c * pose.x) / s
    segs = np.concatenate([NORTH, [[[-3000.0, y_world], [3000.0, y_world]]]])
    obs = detect_line(frame(pose, rng, segs, noise_std=3, blur_px=0.6), CAM)
    assert obs.crossing_seen
    assert abs(obs.crossing_distance_mm - ahead) <= 15.0
    assert not obs.lost
    assert abs(obs.offset_mm - 20.0) <= 5.0 and abs(obs.heading_deg - heading) <= 2.0


def test_t_junction_does_not_pull_the_line():
    rng = np.random.default_rng(4)
    pose = place(0.0, 0.0)
    arm = [[[0.0, 540.0], [3000.0, 540.0]]]                    # crossing only to the right
    obs = detect_line(frame(pose, rng, np.concatenate([NORTH, arm]), noise_std=2), CAM)
    assert obs.crossing_seen and not obs.lost
    assert abs(obs.offset_mm) <= 5.0 and abs(obs.heading_deg) <= 2.0


def test_no_crossing_no_report():
    rng = np.random.default_rng(5)
    for _ in range(40):
        offset, heading = rng.uniform(-90, 90), rng.uniform(-18, 18)
        obs = detect_line(frame(place(offset, heading), rng, noise_std=rng.uniform(0, 6),
                                blur_px=rng.uniform(0, 1), glare=int(rng.integers(0, 2))), CAM)
        assert not obs.crossing_seen
        assert obs.crossing_distance_mm is None


@pytest.mark.parametrize("threshold", [174.0, "auto"])
def test_frames_without_tape_are_lost(threshold):
    rng = np.random.default_rng(6)
    cfg = VisionConfig(threshold=threshold)
    for k in range(30):
        img = frame(Pose(rng.uniform(-3000, 3000), rng.uniform(-3000, 3000), rng.uniform(0, 360)),
                    rng, None, noise_std=rng.uniform(0, 8), blur_px=rng.uniform(0, 1),
                    brightness=rng.uniform(0.5, 1.5), glare=k % 3)
        obs = detect_line(img, CAM, cfg)
        assert obs.lost and obs.reason.startswith("no tape in row")
        assert obs.heading_deg is None and obs.offset_mm is None and obs.quality == 0.0
    covered = render_view(CAM, Pose(), FloorSpec(), NORTH, covered=True, noise_std=4)
    assert detect_line(covered, CAM, cfg).lost


def test_tape_leaving_one_row_is_lost_with_the_row_named():
    rng = np.random.default_rng(8)
    obs = detect_line(frame(place(100.0, 20.0), rng), CAM)   # far row sees beyond the tape
    assert obs.lost and "35" in obs.reason
    assert obs.heading_deg is None


def test_auto_threshold_copes_with_a_dark_scene():
    rng = np.random.default_rng(9)
    img = frame(place(30.0, 5.0), rng, noise_std=2, brightness=0.45)
    # tuned for one light (and the frame not brightened to the floor level first)
    assert detect_line(img, CAM, VisionConfig(threshold=174.0, exposure_level=0)).lost
    obs = detect_line(img, CAM)                                  # `auto`, the default
    assert not obs.lost and abs(obs.offset_mm - 30.0) <= 5.0
    assert 150.0 <= obs.threshold < 174.0


def test_nearest_run_not_the_first_from_the_left():
    rng = np.random.default_rng(10)
    # two parallel tapes: the robot (facing north) is 10 mm right of the tape at x = 0;
    # another tape runs 130 mm to its right, at x = 140
    segs = np.array([[[0.0, -4000.0], [0.0, 4000.0]], [[140.0, -4000.0], [140.0, 4000.0]]])
    pose = Pose(10.0, 0.0, 90.0)
    img = frame(pose, rng, segs, noise_std=2)
    obs = detect_line(img, CAM)
    assert not obs.lost and abs(obs.offset_mm - 10.0) <= 5.0
    # following the other tape: the previous estimate keeps the choice
    other = CAM.project((540.0, -130.0))[0], CAM.project((390.0, -130.0))[0]
    obs2 = detect_line(img, CAM, prev_u=other)
    assert abs(obs2.offset_mm + 130.0) <= 5.0
    obs3 = detect_line(img, CAM, prev_u=float(other[1]))
    assert abs(obs3.offset_mm + 130.0) <= 5.0
    # with the robot left of both tapes the right one is nearer the centre, and is chosen,
    # where the first run from the left would be the other tape
    img = frame(Pose(100.0, 0.0, 90.0), rng, segs, noise_std=2)
    assert abs(detect_line(img, CAM).offset_mm + 40.0) <= 5.0


@pytest.mark.parametrize("size", [(320, 240), (640, 480)])
def test_any_resolution_with_the_camera_scaled(size):
    rng = np.random.default_rng(11)
    cam = CAM.scaled_to(size)
    img = render_view(cam, place(-40.0, 8.0), FloorSpec(), NORTH, rng=rng, noise_std=3)
    obs = detect_line(img, CAM)                      # the 160x120 model, scaled inside
    assert not obs.lost
    assert abs(obs.offset_mm + 40.0) <= 5.0 and abs(obs.heading_deg - 8.0) <= 2.0
    assert abs(obs.points_px[0][1] - ((35 + 0.5) * size[1] / 120 - 0.5)) <= 1.0


@pytest.mark.parametrize("cfg", [VisionConfig(), VisionConfig(open_height=6, open_height_near=11),
                                 VisionConfig(open_height=8, open_height_near=3),
                                 VisionConfig(near_from_row=0.0), VisionConfig(near_from_row=118.0),
                                 VisionConfig(threshold=174.0, open_height_near=7)])
def test_opened_mask_is_the_whole_masks_opening_with_the_taller_one_near(cfg):
    """The shorter opening runs only on the rows above near_from_row and the few below that
    it needs: the opened mask is that of opening the whole mask, the taller opening's below."""
    rng = np.random.default_rng(14)
    segs = np.concatenate([NORTH, [[[-3000.0, 300.0], [3000.0, 300.0]]]])   # a near crossing
    for size in ((160, 120), (640, 480), (200, 150)):
        cam = CAM.scaled_to(size)
        img = render_view(cam, place(20.0, 10.0), FloorSpec(), segs, rng=rng, noise_std=4)
        mask, opened, _ = masks(img, cfg)
        h, sy = size[1], size[1] / 120
        k = max(1, int(round(cfg.open_height * sy)))
        k_near = max(1, int(round(cfg.open_height_near * sy)))
        near = min(h, max(0, int(round(cfg.near_from_row * sy))))
        want = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((k, 1), np.uint8))
        if near < h and k_near != k:
            top = max(0, near - k_near)
            tall = cv2.morphologyEx(mask[top:], cv2.MORPH_OPEN, np.ones((k_near, 1), np.uint8))
            want[near:] = tall[near - top:]
        assert np.array_equal(opened, want), (size, cfg)


def test_without_camera_pixels_only():
    rng = np.random.default_rng(12)
    obs = detect_line(frame(place(0.0, 0.0), rng), None, stamp=12.5)
    assert not obs.lost and obs.points_mm is None and obs.heading_deg is None
    assert obs.offset_mm is None and obs.stamp == 12.5
    assert [round(v) for _, v in obs.points_px] == [35, 55]
    data = obs.to_json()
    assert set(data) == {"lost", "reason", "points_px", "points_mm", "heading_deg",
                         "offset_mm", "crossing", "quality"}
    assert set(data["crossing"]) == {"seen", "distance_mm"}


def test_json_shape_with_camera():
    rng = np.random.default_rng(13)
    data = detect_line(frame(place(10.0, 3.0), rng), CAM).to_json()
    assert len(data["points_px"]) == 2 and len(data["points_mm"]) == 2
    assert isinstance(data["heading_deg"], float) and data["reason"] is None


def test_bad_images_are_input_errors():
    with pytest.raises(InputError, match="3 channels"):
        detect_line(np.zeros((120, 160), np.uint8))
    with pytest.raises(InputError, match="3 channels"):
        detect_line(np.zeros((120, 160, 4), np.uint8))
    with pytest.raises(InputError, match="8-bit"):
        detect_line(np.zeros((120, 160, 3), np.float32))
    with pytest.raises(InputError, match="too small"):
        detect_line(np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(InputError):
        detect_line("not an image")   # type: ignore[arg-type]


def test_config_section_validation():
    cfg = schema.load(VisionConfig, {"threshold": "auto", "rows": [30, 60]}, "vision")
    assert cfg.threshold == "auto" and cfg.rows == (30.0, 60.0)
    assert schema.load(VisionConfig, {"threshold": 180}, "vision").threshold == 180.0
    with pytest.raises(ConfigError, match="vision.threshold"):
        schema.load(VisionConfig, {"threshold": "otsu"}, "vision")
    with pytest.raises(ConfigError, match="vision.open_height"):
        schema.load(VisionConfig, {"open_height": 0}, "vision")
    with pytest.raises(ConfigError, match="vision.colour"):
        schema.load(VisionConfig, {"colour": "red"}, "vision")


def test_observation_is_frozen():
    obs = detect_line(np.zeros((120, 160, 3), np.uint8))
    assert isinstance(obs, LineObservation) and obs.lost
    with pytest.raises(AttributeError):
        obs.lost = False  # type: ignore[misc]
