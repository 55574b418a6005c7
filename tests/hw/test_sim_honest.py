"""The simulator as imperfect as the lab: each `sim:` disturbance does what the physics says.

Every test starts from a *perfect* lab (no calibration error, no noise, no light effects,
straight tape, nodes where the grid says) and turns one key on, then checks the change
against a prediction made by hand from the geometry (the calibration's camera centre and
focal lengths), or against a measurement of the rendered frame.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from gridbt.app.compose import make_simulator
from gridbt.app.runner import RunOptions, run_mission
from gridbt.hw.interfaces import Pose
from gridbt.hw.sim.simulator import Simulator
from gridbt.mission.loading import load_mission
from gridbt.perception.detector import detect_line
from tests.conftest import LAB, MISSIONS

PERFECT = [
    "sim.camera.pitch_error_deg=0", "sim.camera.yaw_error_deg=0", "sim.camera.roll_error_deg=0",
    "sim.camera.height_error_mm=0", "sim.camera.offset_error_mm=[0, 0]",
    "sim.camera.focal_error=0", "sim.camera.noise_std=0", "sim.camera.brightness_jitter=0",
    "sim.camera.white_balance_jitter=0", "sim.camera.image_gradient=[0, 0]",
    "sim.camera.exposure_ms=0", "sim.camera.rolling_shutter_ms=0",
    "sim.floor.light_gradient_per_m=[0, 0]", "sim.floor.tape_fade=0", "sim.floor.tape_wave_mm=0",
    "sim.floor.gloss=0", "sim.node_jitter_mm=0",
]
NORTH = 90.0


def perfect(*keys: str) -> Simulator:
    """A simulator of the lab grid with every disturbance off except `keys`."""
    return make_simulator(load_mission(LAB, [*PERFECT, *keys]))


def frame(sim: Simulator, pose: Pose, motion: tuple[float, float, float] | None = None,
          k: int = 1, t: float = 0.0) -> np.ndarray:
    """What the simulator's (true) camera sees from `pose`."""
    return sim.camera.render_at(t, pose, k, motion)


def observe(sim: Simulator, pose: Pose, **kw):
    """The detector's view of that frame, through the calibration file (as gridbt sees it)."""
    return detect_line(frame(sim, pose, **kw), sim.camera_model)


def cr(img: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)[..., 1].astype(float)


BEFORE_D = Pose(0.0, 1000.0 - 420.0, NORTH)   # on A→D, the crossing at D 420 mm ahead


# ----- the true camera is not the calibration ------------------------------------------------
def test_renderer_and_detector_never_share_a_camera_model():
    sim = perfect()
    assert sim.true_camera is not sim.camera_model
    assert make_simulator(load_mission(LAB)).true_camera is not sim.camera_model
    # the composition root hands the tree the calibration, not the true camera
    from gridbt.app.compose import open_robot
    robot = open_robot(load_mission(LAB))
    try:
        assert robot.context.camera_model is not None
        assert robot.context.camera_model.source == sim.camera_model.source
        assert "moved" not in (robot.context.camera_model.source or "")
    finally:
        robot.close()


@pytest.mark.parametrize("pitch", [2.0, -2.0])
def test_pitch_error_moves_the_crossing_by_the_geometry(pitch):
    """A camera tipped δ further down sees a point at depression angle θ where the
    calibration expects θ − δ: d' = x_c + h / tan(atan(h / (d − x_c)) − δ)."""
    base = observe(perfect(), BEFORE_D)
    tipped = observe(perfect(f"sim.camera.pitch_error_deg={pitch}"), BEFORE_D)
    x_c, _, h = perfect().camera_model.position_mm
    theta = math.atan2(h, base.crossing_distance_mm - x_c)
    predicted = x_c + h / math.tan(theta - math.radians(pitch))
    assert abs(predicted - base.crossing_distance_mm) > 30          # a real shift
    assert tipped.crossing_distance_mm == pytest.approx(predicted, abs=4.0)


def test_yaw_error_turns_the_tape_by_the_angle():
    """A camera turned δ left sees the straight tape ahead δ to the right."""
    base = observe(perfect(), Pose(0.0, 300.0, NORTH))
    for yaw in (2.0, -2.0):
        o = observe(perfect(f"sim.camera.yaw_error_deg={yaw}"), Pose(0.0, 300.0, NORTH))
        assert o.heading_deg - base.heading_deg == pytest.approx(-yaw, abs=0.15)


def test_roll_error_rotates_the_image_about_its_centre():
    """Roll δ about the optical axis moves a row r px above the principal point sideways by
    r·sin δ·fx/fy px (clockwise from behind: rows above the centre move left)."""
    pose = Pose(0.0, 300.0, NORTH)
    base = observe(perfect(), pose)
    cal = perfect().camera_model
    fx, fy, cy = cal.K[0, 0], cal.K[1, 1], cal.K[1, 2]
    for roll in (3.0, -3.0):
        o = observe(perfect(f"sim.camera.roll_error_deg={roll}"), pose)
        for (u0, v), (u1, _) in zip(base.points_px, o.points_px, strict=True):
            predicted = -(cy - v) * math.sin(math.radians(roll)) * fx / fy
            assert u1 - u0 == pytest.approx(predicted, abs=0.25)


def test_height_error_scales_distances():
    """Higher by Δh: the same pixel's ray meets the floor (h+Δh)/h further, so the
    calibration puts a point at d' = x_c + (d − x_c)·h/(h + Δh)."""
    base = observe(perfect(), BEFORE_D)
    higher = observe(perfect("sim.camera.height_error_mm=10"), BEFORE_D)
    x_c, _, h = perfect().camera_model.position_mm
    predicted = x_c + (base.crossing_distance_mm - x_c) * h / (h + 10.0)
    assert higher.crossing_distance_mm == pytest.approx(predicted, abs=4.0)


def test_offset_error_shifts_distance_and_offset():
    """10 mm further forward: everything 10 mm nearer; 10 mm further left: the tape 10 mm
    further right."""
    base = observe(perfect(), BEFORE_D)
    fwd = observe(perfect("sim.camera.offset_error_mm=[10, 0]"), BEFORE_D)
    assert fwd.crossing_distance_mm - base.crossing_distance_mm == pytest.approx(-10.0, abs=4.0)
    pose = Pose(0.0, 300.0, NORTH)
    left = observe(perfect("sim.camera.offset_error_mm=[0, 10]"), pose)
    assert left.offset_mm - observe(perfect(), pose).offset_mm == pytest.approx(-10.0, abs=1.0)


def test_focal_error_magnifies_about_the_principal_point():
    """A focal length (1+f) longer: the row v shows what row cy + (v − cy)/(1+f) showed,
    (1+f) times further from the centre column."""
    pose = Pose(-60.0, 300.0, NORTH)                   # tape 60 mm to the right
    base = observe(perfect(), pose)
    o = observe(perfect("sim.camera.focal_error=0.1"), pose)
    cal = perfect().camera_model
    cx, cy = cal.K[0, 2], cal.K[1, 2]
    (ua, va), (ub, vb) = base.points_px

    def column(v: float) -> float:                    # the straight tape's column, base image
        return ua + (v - va) * (ub - ua) / (vb - va)

    for (u1, v) in o.points_px:
        predicted = cx + 1.1 * (column(cy + (v - cy) / 1.1) - cx)
        assert u1 == pytest.approx(predicted, abs=0.2)
    assert o.points_px[0][0] - base.points_px[0][0] > 2.0


# ----- timestamps ----------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["capture", "request", "arrival"])
def test_stamp_says_what_the_driver_would(kind):
    sim = perfect(f"sim.camera.stamp={kind}", "sim.camera.capture_delay_ms=50")
    seen = {}
    for _ in range(60):
        sim.clock.advance(0.05)
        f = sim.camera.grab()
        seen[f.seq] = f.stamp
    shots = {s.k: s for s in sim.camera.shots()}
    assert len(seen) > 8
    for k, stamp in seen.items():
        s = shots[k]
        assert s.request_t < s.capture_t < s.ready_t
        assert s.capture_t - s.request_t == pytest.approx(0.05)
        want = {"capture": s.capture_t, "request": s.request_t, "arrival": s.ready_t}[kind]
        assert stamp == pytest.approx(want)


def test_a_frame_shows_the_pose_at_its_capture_not_its_stamp():
    """Driving at 400 mm/s, a request-stamped frame was exposed capture_delay later: what
    it shows of the crossing puts the node 400·delay further than odometry-at-stamp says."""
    sim = perfect("sim.camera.stamp=request", "sim.camera.capture_delay_ms=100",
                  "sim.body.curve_noise_deg_per_m=0", "sim.body.side_slip=0")
    truth: list[tuple[float, float]] = []
    errors = []
    while sim.clock.now() < 1.9:
        sim.base.set_velocity(400.0, 0.0, 0.0)
        sim.clock.advance(0.01)
        truth.append((sim.clock.now(), sim.true_pose().y))
        f = sim.camera.grab()
        if sim.clock.now() > 0.8 and f.seq not in {e[0] for e in errors}:
            obs = detect_line(f.image, sim.camera_model)
            if obs.crossing_distance_mm is not None and obs.crossing_distance_mm < 600:
                ts, ys = zip(*truth, strict=True)
                y_at_stamp = float(np.interp(f.stamp, ts, ys))
                errors.append((f.seq, 1000.0 - (y_at_stamp + obs.crossing_distance_mm)))
    assert len(errors) >= 2
    # the body is at 400 mm/s after ~0.5 s: the frame is 100 ms newer than its stamp
    for _, err in errors:
        assert err == pytest.approx(400.0 * 0.1, abs=8.0)


def test_period_makes_the_frame_rate_independent_of_the_latency():
    def frames(*keys: str) -> int:
        sim = perfect(*keys)
        seqs = set()
        for _ in range(100):
            sim.clock.advance(0.05)
            seqs.add(sim.camera.grab().seq)
        return len(seqs)

    fast, slow = frames("sim.camera.period_ms=100"), frames(
        "sim.camera.period_ms=100", "sim.camera.latency_ms=600", "sim.camera.spike_prob=0")
    assert abs(fast - slow) <= 4 and fast >= 45                 # ~10 fps either way
    pulled = frames("sim.camera.latency_ms=600", "sim.camera.spike_prob=0")
    assert pulled <= 10                                          # period 0: the latency rules
    sim = perfect("sim.camera.period_ms=100", "sim.camera.latency_ms=600")
    sim.clock.advance(3.0)
    starts = [s.request_t for s in sim.camera.shots()]
    assert np.allclose(np.diff(starts), 0.1)
    ready = [s.ready_t for s in sim.camera.shots()]
    assert all(b > a for a, b in zip(ready, ready[1:]))          # in order, like a stream


# ----- colour and light -----------------------------------------------------------------------
def test_white_balance_jitter_changes_red_and_blue_per_frame():
    pose = Pose(0.0, 300.0, NORTH)

    def ratios(sim: Simulator) -> np.ndarray:
        out = []
        for k in range(1, 25):
            b, g, r = frame(sim, pose, k=k).reshape(-1, 3).mean(axis=0)
            out.append((b / g, r / g))
        return np.array(out)

    steady = ratios(perfect())
    drift = ratios(perfect("sim.camera.white_balance_jitter=0.05"))
    assert np.std(steady, axis=0).max() < 1e-3
    rel = np.std(drift / steady, axis=0)
    assert np.all((rel > 0.025) & (rel < 0.09))                  # ~5 % on R and on B
    assert abs(np.corrcoef(drift[:, 0], drift[:, 1])[0, 1]) < 0.6  # drawn independently


def test_image_gradient_brightens_one_side_and_darkens_the_bottom():
    pose = Pose(0.0, 300.0, NORTH)
    flat = frame(perfect(), pose).astype(float) + 0.5
    ramp = frame(perfect("sim.camera.image_gradient=[0.2, -0.1]"), pose).astype(float) + 0.5
    ratio = (ramp / flat).mean(axis=2)
    assert ratio[:, 0].mean() == pytest.approx(0.9, abs=0.02)   # left edge: 1 − 0.2/2
    assert ratio[:, -1].mean() == pytest.approx(1.1, abs=0.02)  # right edge: 1 + 0.2/2
    assert ratio[0, :].mean() == pytest.approx(1.05, abs=0.02)  # top: 1 + 0.1/2
    assert ratio[-1, :].mean() == pytest.approx(0.95, abs=0.02)


def test_light_gradient_follows_the_floor_not_the_image():
    """The light is a property of the room: factor 1 + g·x/1000 at world x, wherever the
    robot stands."""
    for pose in (Pose(0.0, 300.0, NORTH), Pose(1000.0, 300.0, 0.0)):
        flat = frame(perfect(), pose).astype(float) + 0.5
        lit = frame(perfect("sim.floor.light_gradient_per_m=[0.2, 0]"), pose).astype(float) + 0.5
        cam = perfect().camera_model
        for u, v in ((20, 100), (140, 100), (80, 30)):
            x, y = cam.unproject((u, v))
            c, s = math.cos(math.radians(pose.phi_deg)), math.sin(math.radians(pose.phi_deg))
            wx = pose.x + c * x - s * y
            assert (lit[v, u] / flat[v, u]).mean() == pytest.approx(1 + 0.2 * wx / 1000,
                                                                    abs=0.02)


def test_shadows_darken_where_they_are_and_move():
    pose = Pose(0.0, 300.0, NORTH)
    cam = perfect().camera_model
    u, v = cam.project((450.0, -150.0))                # a floor point 150 mm right of the tape
    spot = (150.0, 300.0 + 450.0)                      # the same point, world mm
    shade = (f"sim.floor.shadows=[{{center_mm: [{spot[0]:g}, {spot[1]:g}], radius_mm: 60, "
             "depth: 0.5, softness_mm: 40, velocity_mm_s: [0, 100]}]")
    flat = frame(perfect(), pose).astype(float) + 0.5
    dark = frame(perfect(shade), pose, t=0.0).astype(float) + 0.5
    moved = frame(perfect(shade), pose, t=3.0).astype(float) + 0.5   # now 300 mm further on
    iu, iv = int(round(u)), int(round(v))
    assert (dark[iv, iu] / flat[iv, iu]).mean() == pytest.approx(0.5, abs=0.03)
    assert (moved[iv, iu] / flat[iv, iu]).mean() == pytest.approx(1.0, abs=0.01)
    u2, v2 = cam.project((450.0 + 300.0, -150.0))
    iu2, iv2 = int(round(u2)), int(round(v2))
    assert (moved[iv2, iu2] / flat[iv2, iu2]).mean() == pytest.approx(0.5, abs=0.05)
    far = cam.project((450.0, 150.0))                  # the other side of the tape: no shadow
    fu, fv = int(round(far[0])), int(round(far[1]))
    assert (dark[fv, fu] / flat[fv, fu]).mean() == pytest.approx(1.0, abs=0.01)


def test_red_clutter_puts_red_where_it_lies():
    pose = Pose(0.0, 300.0, NORTH)
    cam = perfect().camera_model
    items = ("sim.floor.red_clutter=[{kind: box, at_mm: [-100, 620], size_mm: [100, 60]}, "
             "{kind: cable, points_mm: [[100, 560], [130, 900]], width_mm: 10}, "
             "{kind: tile, at_mm: [-200, 1000]}]")
    clean = cr(frame(perfect(), pose)) >= 174
    red = cr(frame(perfect(items), pose)) >= 174
    new = red & ~clean
    assert new.sum() > 40

    def pixel(wx: float, wy: float) -> tuple[int, int]:
        # world (x, y) seen from a robot at (0, 300) facing +y: forward = y, left = −x
        uv = cam.project((wy - pose.y, -wx))
        return int(round(uv[1])), int(round(uv[0]))

    assert red[pixel(-100, 620)]                       # the box's centre is red
    assert red[pixel(115, 730)]                        # the cable's middle is red
    # nothing new is red away from them: every new red pixel lies on box, cable or tile
    vs, us = np.nonzero(new)
    pts = cam.unproject_many(np.column_stack([us, vs]).astype(float))
    wx, wy = -pts[:, 1], pose.y + pts[:, 0]
    in_box = (np.abs(wx + 100) <= 55) & (np.abs(wy - 620) <= 35)
    d_cable = np.abs((wx - 100) * 340 - (wy - 560) * 30) / math.hypot(30, 340)
    in_tile = (wx >= -400) & (wx <= 0) & (wy >= 800) & (wy <= 1200)
    assert np.all(in_box | (d_cable <= 8) | in_tile)
    # the terracotta tile is redder than the grey ones (Cr up), yet below the tape's red
    # the terracotta tile is redder than the grey ones, less than the tape
    v, u = pixel(-150, 950)
    tile = cr(frame(perfect(items), pose))[v - 2:v + 3, u - 2:u + 3].mean()
    grey = cr(frame(perfect(), pose))[v - 2:v + 3, u - 2:u + 3].mean()
    tape = cr(frame(perfect(), pose))[clean].mean()
    assert grey + 25 < tile < tape - 15


def test_tape_fade_takes_the_red_out_of_the_tape():
    pose = Pose(0.0, 300.0, NORTH)
    img = frame(perfect(), pose)
    tape = cr(img) >= 174
    floor = cr(img)[~tape].mean()
    new_red = cr(img)[tape].mean() - floor
    faded = cr(frame(perfect("sim.floor.tape_fade=0.5"), pose))[tape].mean() - floor
    assert faded / new_red == pytest.approx(0.5, abs=0.1)      # on average half of it gone


def _row_profile(img: np.ndarray, u: int) -> np.ndarray:
    c = cr(img)[:, u]
    p = c - np.median(c)
    return np.where(p > 2.5, p, 0.0)       # the tape's red, not the floor's speckle


def test_exposure_smears_the_crossing_along_the_motion():
    """At 1000 mm/s for 40 ms the floor moves 40 mm: the crossing tape's row profile widens
    like a box filter of that many rows (variance + L²/12)."""
    pose = BEFORE_D
    sim = perfect("sim.camera.exposure_ms=40")
    still = _row_profile(frame(sim, pose, (0.0, 0.0, 0.0)), 130)
    moving = _row_profile(frame(sim, pose, (1000.0, 0.0, 0.0)), 130)

    centre = int(np.argmax(still))
    window = slice(centre - 15, centre + 16)       # the crossing, not the floor's speckle

    def moments(p: np.ndarray) -> tuple[float, float, float]:
        rows = np.arange(len(p))[window]
        p = p[window]
        m = p.sum()
        mean = (rows * p).sum() / m
        return m, mean, ((rows - mean) ** 2 * p).sum() / m

    m0, mean0, var0 = moments(still)
    m1, _, var1 = moments(moving)
    cam = sim.camera_model
    x0 = cam.unproject((130, mean0))[0]
    rows_per_mm = 1.0 / abs(cam.unproject((130, mean0 + 0.5))[0]
                            - cam.unproject((130, mean0 - 0.5))[0])
    length = 40.0 * rows_per_mm
    assert x0 == pytest.approx(420.0, abs=30)
    assert m1 == pytest.approx(m0, rel=0.1)                      # the tape is only smeared
    assert var1 - var0 == pytest.approx(length ** 2 / 12.0, rel=0.35)
    assert np.array_equal(frame(sim, pose, (0.0, 0.0, 0.0)), frame(sim, pose, None))


def test_rolling_shutter_skews_the_tape_while_turning():
    """Turning at ω, row v is exposed (v/(h−1) − ½)·readout after the middle row: the far
    row's point appears rotated by −ω·dt about the robot, the near row's less."""
    pose = Pose(0.0, 300.0, NORTH)
    sim = perfect("sim.camera.rolling_shutter_ms=100")
    base = detect_line(frame(sim, pose, (0.0, 0.0, 0.0)), sim.camera_model)
    turning = detect_line(frame(sim, pose, (0.0, 0.0, 90.0)), sim.camera_model)
    pts = []
    for (x, y), (_, v) in zip(base.points_mm, base.points_px, strict=True):
        a = -math.radians(90.0) * (v / 119.0 - 0.5) * 0.1
        pts.append((x * math.cos(a) - y * math.sin(a), x * math.sin(a) + y * math.cos(a)))
    (x1, y1), (x2, y2) = pts
    predicted = math.degrees(math.atan2(y1 - y2, x1 - x2))
    assert abs(predicted) > 3.0
    assert turning.heading_deg == pytest.approx(predicted, abs=0.5)
    # a global shutter shows no skew while turning
    glob = perfect()
    assert detect_line(frame(glob, pose, (0.0, 0.0, 90.0)), glob.camera_model).heading_deg \
        == pytest.approx(base.heading_deg, abs=0.05)


# ----- body ------------------------------------------------------------------------------------
def test_traction_caps_the_true_acceleration_while_odometry_over_reads():
    """Motors that could reach 800 mm/s in 0.16 s (5000 mm/s²) on a floor that holds
    1000 mm/s²: the body takes 0.8 s; the wheels spin ahead, and odometry reads the
    difference, 800·0.8/2 − 800·0.16/2 = 256 mm, too far."""
    sim = perfect("sim.body.tau_s=0", "sim.body.max_accel_mm_s2=5000",
                  "sim.body.traction_mm_s2=1000", "sim.body.odo_scale_error=0",
                  "sim.body.wheel_scale_sigma=0", "sim.body.slip_sigma=0",
                  "sim.body.heading_drift_deg_per_m=0", "sim.body.curve_noise_deg_per_m=0",
                  "sim.body.side_slip=0", "sim.body.turn_slip=0")
    start, odo0 = sim.true_pose(), sim.odometry.pose
    speeds = []
    while sim.clock.now() < 1.2:
        sim.base.set_velocity(800.0, 0.0, 0.0)
        sim.clock.advance(0.01)
        speeds.append(sim.truth.velocity.vx)
    accel = np.diff(speeds) / 0.01
    assert accel.max() <= 1000.0 * 1.001 and accel.max() > 990.0
    assert speeds[int(0.75 / 0.01)] < 800.0 and speeds[-1] == pytest.approx(800.0)
    true = math.dist((start.x, start.y), (sim.true_pose().x, sim.true_pose().y))
    odo = math.dist((odo0.x, odo0.y), (sim.odometry.pose.x, sim.odometry.pose.y))
    assert odo - true == pytest.approx(256.0, abs=8.0)
    # without the limit (traction above the motors') body and wheels agree
    free = perfect("sim.body.tau_s=0", "sim.body.max_accel_mm_s2=5000",
                   "sim.body.traction_mm_s2=6000")
    while free.clock.now() < 1.2:
        free.base.set_velocity(800.0, 0.0, 0.0)
        free.clock.advance(0.01)
    assert free.truth.velocity.vx == pytest.approx(800.0)


def test_tape_wave_curves_the_tape_and_the_camera_sees_it():
    flat = perfect()
    assert np.allclose(flat.tape[:, :, 0][np.isclose(flat.tape[:, 0, 0], flat.tape[:, 1, 0])]
                       % 1000.0, 0.0)
    sim = perfect("sim.floor.tape_wave_mm=8")
    # the pieces of A→D (x ≈ 0, y from 0 to 1000): zero at the nodes, at most 8 mm off
    x, y = sim.tape[:, :, 0], sim.tape[:, :, 1]
    ad = sim.tape[(np.abs(x).max(axis=1) < 20) & (y.min(axis=1) >= -20) & (y.max(axis=1) <= 1020)]
    xs, ys = ad[:, :, 0].ravel(), ad[:, :, 1].ravel()
    assert np.abs(xs).max() <= 8.0 + 1e-9 and np.abs(xs).max() > 0.5
    order = np.argsort(ys)
    assert abs(xs[order][0]) < 1e-9 and abs(xs[order][-1]) < 1e-9   # zero at both nodes
    # the detector sees the tape where it really is (robot on the straight line at y=300)
    o = observe(sim, Pose(0.0, 300.0, NORTH))
    for x, y in o.points_mm:
        wave = float(np.interp(300.0 + x, ys[order], xs[order]))
        assert y == pytest.approx(-wave, abs=1.0)              # world +x is the robot's right


# ----- ground truth ------------------------------------------------------------------------------
def test_final_error_is_taken_at_rest_from_the_true_goal():
    mission = load_mission(LAB, ["goal.node=D", "sim.seed=3"])
    summary, ex = run_mission(mission, RunOptions())
    assert summary.status == "SUCCESS"
    rest = ex.ground_truth.rest
    assert rest["t"] > summary.time_s                          # after the tree ended, at rest
    out = summary.to_json()
    # recompute from the true node (jittered) and the pose at rest
    sim = make_simulator(mission)
    gx, gy = sim.node_position("D")
    x, y = rest["truth"]
    assert out["final_error_mm"] == pytest.approx(math.hypot(x - gx, y - gy), abs=0.1)
    assert abs(out["final_heading_error_deg"]) < 5


# ----- the lab day and the bad day ---------------------------------------------------------------
def test_bad_day_turns_everything_up_yet_stays_plausible():
    lab, bad = load_mission(LAB).sim, load_mission(MISSIONS / "lab_bad_day.yaml").sim
    assert abs(bad.camera.pitch_error_deg) > abs(lab.camera.pitch_error_deg)
    assert bad.camera.stamp != "capture" and bad.camera.latency_ms >= lab.camera.latency_ms
    assert bad.camera.white_balance_jitter > lab.camera.white_balance_jitter
    assert bad.floor.shadows and bad.floor.red_clutter
    assert bad.floor.tape_fade > lab.floor.tape_fade
    assert bad.floor.tape_wave_mm > lab.floor.tape_wave_mm
    assert bad.body.traction_mm_s2 < lab.body.traction_mm_s2
    assert bad.camera.exposure_ms > lab.camera.exposure_ms
    assert abs(bad.camera.pitch_error_deg) <= 4 and bad.camera.latency_ms <= 500


def test_bad_day_is_deterministic_per_seed():
    def trace(seed: int) -> list:
        sim = make_simulator(load_mission(MISSIONS / "lab_bad_day.yaml", [f"sim.seed={seed}"]))
        out = []
        for k in range(30):
            sim.base.set_velocity(300, 0, 10 * math.sin(k / 4))
            sim.clock.advance(0.05)
            f = sim.camera.grab()
            out.append((sim.true_pose(), sim.odometry.pose, f.seq, f.stamp,
                        float(f.image.astype(float).mean())))
        return out

    assert trace(5) == trace(5) and trace(5) != trace(6)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(1, 11))
def test_lab_mission_succeeds_on_the_lab_day(seed):
    summary, _ = run_mission(load_mission(LAB, [f"sim.seed={seed}"]), RunOptions())
    assert summary.status == "SUCCESS", summary
    assert summary.final_node == "I"
