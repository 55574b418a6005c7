"""Control layer: line geometry, pure pursuit, compensation, stability, progress, turns."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gridbt.config import schema
from gridbt.control.config import ControlConfig
from gridbt.control.geometry import (
    OdometryHistory,
    fit_line,
    line_geometry,
    pure_pursuit_curvature,
    to_current,
    wrap_deg,
)
from gridbt.control.kinematics import integrate_pose
from gridbt.control.line_follower import LineFollower, lookahead_warning, min_stable_lookahead
from gridbt.control.progress import EdgeProgress
from gridbt.control.regulation import age_speed, speed_factor, stop_speed
from gridbt.control.turns import TurnController
from gridbt.errors import ConfigError
from gridbt.hw.interfaces import Pose


def obs(points, crossing=None, lost=False, reason=None, crossing_heading=None):
    """A stand-in for vision.LineObservation with the fields the controllers read."""
    return SimpleNamespace(points_mm=points, lost=lost, crossing_distance_mm=crossing,
                           reason=reason, crossing_heading_deg=crossing_heading)


# ----- geometry -------------------------------------------------------------------------
@pytest.mark.parametrize(
    "p1, p2, heading, offset",
    [
        ((400, 50), (550, 50), 0.0, 50.0),          # parallel, 50 mm to the left
        ((400, -30), (550, -30), 0.0, -30.0),       # to the right
        ((0, 0), (100, 100), 45.0, 0.0),            # through the centre, bending left
        ((400, 0), (500, -100), -45.0, 400 / math.sqrt(2)),  # nearest point (200, 200)
        ((550, 50), (400, 50), 0.0, 50.0),          # point order does not matter
    ],
)
def test_line_geometry(p1, p2, heading, offset):
    h, e = line_geometry(p1, p2)
    assert h == pytest.approx(heading)
    assert e == pytest.approx(offset)


def test_line_geometry_matches_spec_formula():
    # the original's formula: x = C / sqrt(A² + B²) for the line A·x + B·y + C = 0
    # (up to the sign convention)
    rng = np.random.default_rng(3)
    for _ in range(50):
        p1 = rng.uniform(200, 600, 2) * (1, 0.3)
        p2 = p1 + rng.uniform(50, 200) * np.array([1.0, rng.uniform(-0.5, 0.5)])
        a, b = p2[1] - p1[1], p1[0] - p2[0]
        c = -(a * p1[0] + b * p1[1])
        _, e = line_geometry(tuple(p1), tuple(p2))
        assert abs(e) == pytest.approx(abs(c) / math.hypot(a, b))
        # the closest point of the line to the robot is e·(left normal)
        d = (p2 - p1) / np.linalg.norm(p2 - p1)
        q = p1 - np.dot(p1, d) * d
        assert q @ np.array([-d[1], d[0]]) == pytest.approx(e)


def test_line_geometry_degenerate():
    with pytest.raises(ValueError):
        line_geometry((1, 2), (1, 2))


def test_fit_line_orients_forward():
    c, d = fit_line(np.array([[500.0, 10.0], [400.0, 0.0], [300.0, -10.0]]))
    assert d[0] > 0
    assert c == pytest.approx([400.0, 0.0])
    assert math.degrees(math.atan2(d[1], d[0])) == pytest.approx(math.degrees(math.atan(0.1)))


def test_wrap_deg():
    assert wrap_deg(190) == -170 and wrap_deg(-180) == 180 and wrap_deg(720) == 0


# ----- pure pursuit -----------------------------------------------------------------------
def test_pure_pursuit_signs_and_formula():
    L = 400.0
    assert pure_pursuit_curvature(0.0, 0.0, L) == 0.0
    assert pure_pursuit_curvature(30.0, 0.0, L) > 0      # line to the left: turn left
    assert pure_pursuit_curvature(-30.0, 0.0, L) < 0
    assert pure_pursuit_curvature(0.0, 5.0, L) > 0       # tape bends left: turn left
    e, th = 25.0, math.radians(-4.0)
    # Ollero & Heredia's form with their heading error phi = −(our line heading)
    phi = -th
    want = 2 / L**2 * (e * math.cos(phi) - math.sqrt(L**2 - e**2) * math.sin(phi))
    assert pure_pursuit_curvature(e, math.degrees(th), L) == pytest.approx(want)
    # the goal point on the line at distance L lies on the commanded arc
    gamma = pure_pursuit_curvature(e, math.degrees(th), L)
    d = np.array([math.cos(th), math.sin(th)])
    g = e * np.array([-d[1], d[0]]) + math.sqrt(L**2 - e**2) * d
    assert np.hypot(*g) == pytest.approx(L)
    assert gamma == pytest.approx(2 * g[1] / L**2)


def test_pure_pursuit_clamps_far_line():
    assert pure_pursuit_curvature(1000.0, 0.0, 400.0) == pytest.approx(2 / 400.0)


def test_speed_regulation():
    cfg = ControlConfig()
    assert speed_factor(cfg, 1.0, 5.0) == 1.0
    assert speed_factor(cfg, 30.0, 0.0) < 0.5
    assert speed_factor(cfg, 0.0, 200.0) < 0.5
    assert stop_speed(0.0, 300, 15) == 0.0
    assert stop_speed(0.2, 300, 15) == 15
    assert stop_speed(1.0, 300, 15) == pytest.approx(math.sqrt(600))
    assert stop_speed(150.0, 300, 15) == pytest.approx(300.0)


# ----- latency compensation ----------------------------------------------------------------
def test_to_current_forward_and_rotation():
    pts = np.array([[500.0, 0.0], [400.0, 20.0]])
    moved = to_current(pts, Pose(0, 0, 90), Pose(0, 100, 90))     # 100 mm forward
    assert moved == pytest.approx(np.array([[400.0, 0.0], [300.0, 20.0]]))
    turned = to_current(pts, Pose(0, 0, 0), Pose(0, 0, 90))        # turned left 90°
    assert turned == pytest.approx(np.array([[0.0, -500.0], [20.0, -400.0]]))


def test_history_interpolates_and_forgets():
    h = OdometryHistory(horizon_s=1.0)
    assert h.at(0.0) is None
    h.add(0.0, Pose(0, 0, 350))
    h.add(1.0, Pose(100, 0, 10))
    mid = h.at(0.5)
    assert (mid.x, mid.y, wrap_deg(mid.phi_deg)) == pytest.approx((50, 0, 0))
    assert h.at(-5).x == 0 and h.at(5).x == 100
    for k in range(2, 40):
        h.add(k * 0.1 + 1.0, Pose(100 + k, 0, 10))
    assert len(h) < 15
    with pytest.raises(ValueError):
        h.add(0.0, Pose())


def _line_at(pose: Pose, a=(0.0, 0.0), b=(0.0, 3000.0), xs=(536.0, 385.0)):
    """Robot-frame points of the world line a→b at forward distances xs (ground truth)."""
    pts = []
    ang = math.radians(pose.phi_deg)
    c, s = math.cos(ang), math.sin(ang)
    d = np.subtract(b, a) / math.dist(a, b)
    for x in xs:
        # intersect the robot's forward ray offset sideways: solve for y at robot x
        # world point p = pose + R·(x, y) on the line: cross(d, p − a) = 0
        o = np.array([pose.x + c * x, pose.y + s * x]) - a
        left = np.array([-s, c])
        y = -(d[0] * o[1] - d[1] * o[0]) / (d[0] * left[1] - d[1] * left[0])
        pts.append((x, y))
    return pts


def test_follower_steers_toward_line():
    f = LineFollower(ControlConfig())
    f.reset(Pose(), 0.0)
    f.observe(obs([(536.0, 40.0), (385.0, 40.0)]), 0.0)
    v = None
    for k in range(1, 30):
        v = f.command(Pose(), k * 0.05)
    assert v.vx > 0 and v.omega > 0 and v.vy > 0
    assert f.state.offset_mm == pytest.approx(40.0)


def test_follower_acceleration_limit():
    cfg = ControlConfig(speed_mm_s=400, accel_mm_s2=500)
    f = LineFollower(cfg)
    f.reset(Pose(), 0.0)
    speeds = []
    for k in range(1, 30):
        f.observe(obs([(536.0, 0.0), (385.0, 0.0)]), k * 0.05 - 0.25)   # frames keep coming
        speeds.append(f.command(Pose(), k * 0.05).vx)
    assert max(np.diff(speeds)) <= 500 * 0.05 + 1e-9
    assert speeds[-1] == pytest.approx(400)


def test_speed_falls_smoothly_with_the_age_of_the_newest_frame():
    """Cruise while frames are fresh; beyond `fresh_frame_s` the limit falls as
    cruise / (1 + (age − fresh) / half): halved half a second later, no step anywhere."""
    cfg = ControlConfig(speed_mm_s=600, fresh_frame_s=0.6, frame_age_half_s=0.5)
    assert age_speed(cfg, 0.3) == 600 and age_speed(cfg, 0.6) == 600
    assert age_speed(cfg, 1.1) == pytest.approx(300)
    assert age_speed(cfg, 2.6) == pytest.approx(600 / 5)
    ages = np.linspace(0.0, 4.0, 401)
    limits = np.array([age_speed(cfg, a) for a in ages])
    # never rising, never a step: at most 12 mm/s per 10 ms (1200 mm/s per s, just past fresh)
    assert np.all(np.diff(limits) <= 1e-9) and np.max(np.abs(np.diff(limits))) <= 12.0
    # the follower obeys it: one old frame, then none for 2 s (latency of 2 s)
    f = LineFollower(cfg)
    f.reset(Pose(), 0.0)
    f.observe(obs([(536.0, 0.0), (385.0, 0.0)]), -0.04)       # exposed at 0
    v = [f.command(Pose(), t).vx for t in np.arange(0.05, 2.05, 0.05)]
    assert v[-1] == pytest.approx(age_speed(cfg, 2.0), rel=0.05) and v[-1] > 100


def test_follower_stops_at_end_and_without_line():
    f = LineFollower(ControlConfig())
    f.reset(Pose(), 0.0)
    assert f.command(Pose(), 0.05).vx == 0.0             # nothing seen yet: stand still
    f.observe(obs([(536.0, 0.0), (385.0, 0.0)]), 0.05)
    assert f.command(Pose(), 0.1, remaining_mm=0.0).vx == 0.0


@pytest.mark.parametrize("compensate", [True, False])
def test_compensation_moves_old_observation(compensate):
    cfg = ControlConfig(latency_compensation=compensate)
    f = LineFollower(cfg)
    f.reset(Pose(0, 0, 90), 0.0)
    # captured at t=0 from (0,0) facing north: tape 40 mm to the left (x = −40 world)
    f.observe(obs(_line_at(Pose(0, 0, 90), (-40, 0), (-40, 3000))), 0.0)
    # by t=0.25 the robot has slid 30 mm left (odometry): the tape is now only 10 mm left
    f.command(Pose(-30, 60, 90), 0.25)
    expected = 10.0 if compensate else 40.0
    assert f.state.offset_mm == pytest.approx(expected, abs=1e-6)


def test_end_zone_drops_points_past_the_node():
    f = LineFollower(ControlConfig())
    f.reset(Pose(0, 0, 90), 0.0)
    f.observe(obs([(536.0, 0.0), (385.0, 0.0)]), 0.0)
    f.command(Pose(0, 0, 90), 0.05, remaining_mm=450.0)
    assert f.in_end_zone
    # the far point (past the node) belongs to the next edge, which runs at an angle
    f.observe(obs([(536.0, 60.0), (385.0, 0.0)]), 0.05)
    f.command(Pose(0, 0, 90), 0.1, remaining_mm=450.0)
    assert f.state.heading_deg == pytest.approx(0.0, abs=1e-9)
    f.observe(obs([(536.0, 60.0), (385.0, 8.0)]), 0.1)  # one point left: offset only
    f.command(Pose(0, 0, 90), 0.15, remaining_mm=450.0)
    assert f.state.offset_mm == pytest.approx(8.0)
    assert f.state.heading_deg == pytest.approx(0.0, abs=1e-9)
    assert f.state.end_zone


# ----- stability ----------------------------------------------------------------------------
def _delay_loop_peak(V, T, tau, L, t_end=60.0, dt=2e-3):
    """Time-domain check of the linearised loop: late |y| after an initial 10 mm offset."""
    n, d = int(t_end / dt), int(round(tau / dt))
    y, yd, g = 10.0, 0.0, 0.0
    buf = [0.0] * (d + 1)
    late = 0.0
    for k in range(n):
        buf.append(-2 / L**2 * (y + L * yd / V))
        g += dt * (buf.pop(0) - g) / T
        yd += dt * V * V * g
        y += dt * yd
        if k > n - 3000:
            late = max(late, abs(y))
    return late


def test_min_stable_lookahead_without_delay_is_vt():
    assert min_stable_lookahead(300.0, 0.1, 0.0) == pytest.approx(30.0, rel=2e-3)
    assert min_stable_lookahead(20.0, 0.2, 0.0) == pytest.approx(4.0, rel=2e-3)


def test_min_stable_lookahead_grows_with_delay_and_checks_in_time():
    V, T = 300.0, 0.1
    prev = 0.0
    for tau in (0.05, 0.15, 0.25, 0.35):
        L = min_stable_lookahead(V, T, tau)
        assert L > prev and L > V * T
        prev = L
    L = min_stable_lookahead(V, T, 0.25)
    assert _delay_loop_peak(V, T, 0.25, 1.1 * L) < 1.0
    assert _delay_loop_peak(V, T, 0.25, 0.9 * L) > 10.0


def test_min_stable_lookahead_bad_input():
    with pytest.raises(ValueError):
        min_stable_lookahead(0.0, 0.1, 0.1)


def test_lookahead_warning():
    cfg = ControlConfig(speed_mm_s=400, lookahead_mm=200, latency_compensation=False)
    msg = lookahead_warning(cfg, lag_s=0.1, latency_s=0.25)
    assert msg and "lookahead_mm=200" in msg and "minimum stable" in msg
    assert lookahead_warning(dataclasses.replace(cfg, latency_compensation=True), 0.1, 0.25) \
        is None
    assert lookahead_warning(dataclasses.replace(cfg, lookahead_mm=800), 0.1, 0.25) is None


# ----- edge progress -------------------------------------------------------------------------
def test_edge_progress_odometry_and_margin():
    cfg = ControlConfig(stop_margin_mm=5.0)
    p = EdgeProgress(1000.0, cfg)
    p.start(Pose(0, 0, 90))
    rem, done = p.update(Pose(3, 400, 90))
    assert rem == pytest.approx(600.0) and not done
    rem, done = p.update(Pose(0, 996, 90))
    assert done


def test_edge_progress_relocalises_on_crossing():
    cfg = ControlConfig()
    h = OdometryHistory()
    p = EdgeProgress(1000.0, cfg, h)
    p.start(Pose(0, 0, 90))
    for k, y in enumerate(range(0, 700, 50)):
        h.add(k * 0.1, Pose(0, y, 90))
    # far from the end a crossing is not trusted
    p.update(Pose(0, 50, 90), obs(None, crossing=930.0), stamp=0.1)
    assert p.end_mm == 1000.0
    # near the end: the real node is 30 mm further than the grid says
    rem, _ = p.update(Pose(0, 650, 90), obs(None, crossing=380.0), stamp=1.3)
    assert p.end_mm == pytest.approx(1030.0) and rem == pytest.approx(380.0)
    # an outlier (another tape far away) is ignored
    p.update(Pose(0, 650, 90), obs(None, crossing=900.0), stamp=1.3)
    assert p.end_mm == pytest.approx(1030.0)


def test_edge_progress_trusts_the_nearest_crossings():
    """A calibration's range error grows with the square of the distance: a crossing seen
    further than relocalise_from_mm does not count, and the nearest sightings weigh most
    (1/distance⁴)."""
    cfg = ControlConfig(relocalise_last=3, relocalise_from_mm=600.0)
    p = EdgeProgress(1000.0, cfg)
    p.start(Pose(0, 0, 90))
    seen = [(400, 640.0), (450, 575.0), (500, 530.0), (550, 478.0), (600, 431.0)]
    for y, d in seen:
        p.update(Pose(0, y, 90), obs(None, crossing=d))
    assert len(p.crossings) == 4                      # 640 mm ahead: too far
    nodes = np.array([500 + 530, 550 + 478, 600 + 431])
    w = 1.0 / np.array([530.0, 478.0, 431.0]) ** 4
    assert p.end_mm == pytest.approx(float(np.sum(w * nodes) / np.sum(w)))


def test_edge_progress_uses_capture_pose_when_compensating():
    h = OdometryHistory()
    h.add(0.0, Pose(0, 600, 90))
    h.add(0.25, Pose(0, 675, 90))
    for comp, want in ((True, 1000.0), (False, 1075.0)):
        p = EdgeProgress(1000.0, ControlConfig(latency_compensation=comp), h)
        p.start(Pose(0, 0, 90))
        p.update(Pose(0, 675, 90), obs(None, crossing=400.0), stamp=0.0)
        assert p.end_mm == pytest.approx(want)


def test_edge_progress_pause_resume_keeps_distance():
    p = EdgeProgress(1000.0)
    p.start(Pose(0, 0, 90))
    p.update(Pose(0, 300, 90))
    p.resume(Pose(500, 500, 90))       # odometry re-zeroed elsewhere during the pause
    rem, _ = p.update(Pose(500, 600, 90))
    assert rem == pytest.approx(600.0)
    with pytest.raises(ValueError):
        EdgeProgress(0.0)


# ----- turns ---------------------------------------------------------------------------------
def _run_turn(ctl: TurnController, lag_s=0.1, dt=0.05, line_world_deg=None, t_end=15.0,
              pause_at=None):
    """Drive a TurnController on a first-order-lag rotation plant with perfect odometry."""
    pose, w, t = Pose(0, 0, 90), 0.0, 0.0
    ctl.start(pose, t)
    done, cmd = False, 0.0
    while t < t_end:
        if line_world_deg is not None:
            # the tape seen ahead from the current pose, heading relative to the robot
            rel = math.radians(line_world_deg - pose.phi_deg)
            ctl.observe(obs([(536.0 * math.cos(rel), 536.0 * math.sin(rel)),
                             (385.0 * math.cos(rel), 385.0 * math.sin(rel))]), t)
        v, done = ctl.command(pose, t)
        if done:
            break
        cmd = v.omega
        if pause_at is not None and t >= pause_at:
            return pose, t, False
        for _ in range(10):
            w += (cmd - w) * (1 - math.exp(-dt / 10 / lag_s))
            pose = integrate_pose(pose, 0.0, 0.0, w * dt / 10)
        t += dt
    for _ in range(40):  # coast to rest
        w += (0 - w) * (1 - math.exp(-dt / 10 / lag_s))
        pose = integrate_pose(pose, 0.0, 0.0, w * dt / 10)
    return pose, t, done


@pytest.mark.parametrize("angle", [90.0, -90.0, 180.0])
def test_turn_trapezoid_reaches_angle(angle):
    cfg = ControlConfig(align_after_turn=False)
    pose, t, done = _run_turn(TurnController(angle, cfg))
    assert done
    assert wrap_deg(pose.phi_deg - 90.0 - angle) == pytest.approx(0.0, abs=1.2)
    assert t < abs(angle) / cfg.turn_speed_deg_s + 2.0


def test_90_degree_turn_at_180_deg_s_rests_on_target_within_1_2_s():
    """The body lags its set-point by 0.1 s: the rates sent lead it, so that it is at rest on
    the target when the turn says done (no settling afterwards)."""
    cfg = ControlConfig(turn_speed_deg_s=180.0, body_lag_s=0.1)
    ctl = TurnController(-90.0, cfg)
    pose, w, t = Pose(0, 0, 90), 0.0, 0.0
    ctl.start(pose, t)
    while True:
        v, done = ctl.command(pose, t)
        if done:
            break
        for _ in range(10):          # a first-order lag of 0.1 s, the rate averaged per step
            w_new = w + (v.omega - w) * (1 - math.exp(-0.005 / 0.1))
            pose = integrate_pose(pose, 0.0, 0.0, 0.5 * (w + w_new) * 0.005)
            w = w_new
        t += 0.05
    assert t <= 1.2
    assert abs(w) < cfg.rest_rate_deg_s                      # at rest
    assert wrap_deg(pose.phi_deg - 0.0) == pytest.approx(0.0, abs=1.2)


def test_turn_aims_at_the_crossing_seen_on_the_way():
    cfg = ControlConfig()
    ctl = TurnController(-90.0, cfg)
    ctl.start(Pose(0, 0, 90), 0.0, target_deg=182.0)   # the crossing runs at 2° (axial)
    assert ctl.target_source == "crossing" and ctl.angle_deg == pytest.approx(-88.0)
    far = TurnController(-90.0, cfg)
    far.start(Pose(0, 0, 90), 0.0, target_deg=20.0)     # 20° off: not the tape to turn to
    assert far.target_source == "odometry" and far.angle_deg == -90.0


def test_turn_rate_and_acceleration_limits():
    # without a lag to lead, the rates sent are the trapezoid itself
    cfg = ControlConfig(align_after_turn=False, turn_speed_deg_s=60, turn_accel_deg_s2=120,
                        body_lag_s=0.0)
    ctl = TurnController(-90.0, cfg)
    pose, t = Pose(), 0.0
    ctl.start(pose, t)
    rates = []
    while True:
        v, done = ctl.command(pose, t)
        if done:
            break
        rates.append(v.omega)
        pose = integrate_pose(pose, 0.0, 0.0, v.omega * 0.05)
        t += 0.05
    assert min(rates) >= -60.0 - 1e-9
    moving = [r for r in rates if r != 0.0]
    assert max(abs(np.diff(moving))) <= 120 * 0.05 + 1e-9
    assert abs(moving[-1]) <= 120 * 0.05 + 1e-9  # the last step down to rest is small too


def test_turn_aligns_to_tape():
    cfg = ControlConfig(align_after_turn=True)
    # the tape after the turn really runs at 2° off the odometry's 0°
    pose, _, done = _run_turn(TurnController(-90.0, cfg), line_world_deg=2.0)
    assert done
    assert wrap_deg(pose.phi_deg - 2.0) == pytest.approx(0.0, abs=cfg.align_tolerance_deg + 0.5)


def test_turn_without_tape_times_out_unaligned():
    cfg = ControlConfig(align_timeout_s=1.0, align_after_turn=True)
    ctl = TurnController(90.0, cfg)
    _, _, done = _run_turn(ctl)
    assert done and ctl.aligned is False


def test_turn_resume_continues_remaining_angle():
    cfg = ControlConfig(align_after_turn=False)
    ctl = TurnController(90.0, cfg)
    pose, t, done = _run_turn(ctl, pause_at=0.6, t_end=5)
    assert not done
    turned = ctl.remaining_deg
    assert 0 < turned < 90
    ctl.resume(pose, t + 3.0)
    assert ctl.remaining_deg == pytest.approx(turned)


# ----- config section ---------------------------------------------------------------------
def test_control_config_defaults_and_bounds():
    cfg = schema.load(ControlConfig, {}, "control")
    assert cfg.speed_mm_s == 600 and cfg.turn_speed_deg_s == 180 and cfg.latency_compensation
    with pytest.raises(ConfigError, match="control.lookahead_mm"):
        schema.load(ControlConfig, {"lookahead_mm": -1}, "control")
    with pytest.raises(ConfigError, match="unknown key"):
        schema.load(ControlConfig, {"lookahed_mm": 300}, "control")
    for f in dataclasses.fields(ControlConfig):
        assert f.metadata.get("doc"), f.name


# ----- properties ----------------------------------------------------------------------------
@given(st.floats(-300, 300), st.floats(-60, 60), st.floats(100, 2000))
def test_pure_pursuit_mirror_symmetry(e, th, L):
    assert pure_pursuit_curvature(-e, -th, L) == pytest.approx(-pure_pursuit_curvature(e, th, L),
                                                               abs=1e-15)
    assert abs(pure_pursuit_curvature(e, th, L)) <= 2.0 / L + 1e-12


@given(st.floats(-500, 500), st.floats(-500, 500), st.floats(-180, 180),
       st.floats(-200, 200), st.floats(-200, 200), st.floats(-180, 180))
def test_to_current_inverts(x, y, phi, dx, dy, dphi):
    pts = np.array([[400.0, 10.0], [550.0, -20.0]])
    a, b = Pose(x, y, phi), Pose(x + dx, y + dy, phi + dphi)
    back = to_current(to_current(pts, a, b), b, a)
    assert back == pytest.approx(pts, abs=1e-6)
