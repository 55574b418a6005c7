"""Omni-wheel kinematics (the Robotino's published wheel geometry) and odometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gridbt.control.kinematics import (
    Odometry,
    OmniGeometry,
    integrate_pose,
    robot_velocity,
    wheel_rpm,
)
from gridbt.hw.interfaces import Pose

# The Robotino's published kinematics written out by hand: k = 60·16/(2π·0.040),
# directions v0, v1, v2, rb = 0.132 m.
K = 60.0 * 16.0 / (2.0 * math.pi * 0.040)
DIRS = ((-math.sqrt(3) / 2, 0.5), (0.0, -1.0), (math.sqrt(3) / 2, 0.5))


def spec_rpm(vx_mm_s: float, vy_mm_s: float, omega_deg_s: float, rb_m: float = 0.132):
    """m_i = (v_i·(vx, vy) + rb·ω)·k in m/s and rad/s."""
    vx, vy, w = vx_mm_s / 1000.0, vy_mm_s / 1000.0, math.radians(omega_deg_s)
    return tuple((d[0] * vx + d[1] * vy + rb_m * w) * K for d in DIRS)


def test_k_constant_matches_spec():
    assert OmniGeometry().rpm_per_m_s == pytest.approx(3819.7, abs=0.05)


@pytest.mark.parametrize(
    "vx, vy, omega, expected",
    [
        (1000.0, 0.0, 0.0, (-3307.9, 0.0, 3307.9)),
        (0.0, 1000.0, 0.0, (1909.9, -3819.7, 1909.9)),
        (0.0, 0.0, math.degrees(1.0), (504.2, 504.2, 504.2)),
        (200.0, 0.0, 0.0, (-661.6, 0.0, 661.6)),
        (0.0, -100.0, 0.0, (-191.0, 382.0, -191.0)),
        (300.0, 50.0, 45.0, None),
        (-150.0, 80.0, -90.0, None),
        (20.0, 0.0, 0.0, None),
    ],
)
def test_wheel_rpm_table(vx, vy, omega, expected):
    got = wheel_rpm(vx, vy, omega)
    want = spec_rpm(vx, vy, omega)
    assert got == pytest.approx(want, rel=1e-12, abs=1e-9)
    if expected is not None:
        assert got == pytest.approx(expected, abs=0.1)


def test_older_firmware_base_radius():
    geom = OmniGeometry(base_radius_mm=125.0)
    assert wheel_rpm(100.0, -30.0, 60.0, geom) == pytest.approx(
        spec_rpm(100.0, -30.0, 60.0, rb_m=0.125), rel=1e-12)


def test_pure_rotation_same_rpm_on_all_wheels():
    m = wheel_rpm(0.0, 0.0, 90.0)
    assert m[0] == pytest.approx(m[1]) == pytest.approx(m[2])
    assert m[0] == pytest.approx(0.132 * math.radians(90.0) * K)
    assert m[0] > 0  # counter-clockwise robot rotation = positive wheel speeds


@given(st.floats(-2000, 2000), st.floats(-2000, 2000), st.floats(-720, 720))
def test_round_trip(vx, vy, omega):
    back = robot_velocity(*wheel_rpm(vx, vy, omega))
    assert back == pytest.approx((vx, vy, omega), abs=1e-9, rel=1e-9)


def test_integrate_pose_straight_and_arc():
    p = integrate_pose(Pose(0.0, 0.0, 90.0), 100.0, 0.0, 0.0)
    assert (p.x, p.y, p.phi_deg) == pytest.approx((0.0, 100.0, 90.0), abs=1e-9)
    p = integrate_pose(Pose(0.0, 0.0, 0.0), 0.0, 50.0, 0.0)  # left = +y when facing east
    assert (p.x, p.y) == pytest.approx((0.0, 50.0), abs=1e-9)
    # a quarter circle of radius R in many small steps ends at (R, R)
    R, n = 500.0, 400
    p = Pose()
    step = R * math.pi / 2 / n
    for _ in range(n):
        p = integrate_pose(p, step, 0.0, 90.0 / n)
    assert (p.x, p.y, p.phi_deg) == pytest.approx((R, R, 90.0), abs=1e-3)


def test_odometry_from_ticks_matches_velocity():
    geom = OmniGeometry()
    odo_t = Odometry(pose=Pose(0.0, 0.0, 90.0))
    odo_v = Odometry(pose=Pose(0.0, 0.0, 90.0))
    vel = (250.0, 40.0, 12.0)
    rpm = np.array(wheel_rpm(*vel))
    ticks = np.zeros(3)
    odo_t.update_ticks(tuple(int(t) for t in ticks))
    dt = 0.01
    for _ in range(200):
        ticks += rpm / 60.0 * dt * geom.ticks_per_rev
        odo_t.update_ticks(tuple(int(round(t)) for t in ticks))
        odo_v.update_velocity(*vel, dt)
    a, b = odo_t.pose, odo_v.pose
    assert math.hypot(a.x - b.x, a.y - b.y) < 0.5
    assert a.phi_deg == pytest.approx(b.phi_deg, abs=0.05)
    assert b.phi_deg == pytest.approx(90.0 + 24.0)


def test_odometry_ticks_straight_100mm():
    geom = OmniGeometry()
    per_mm = geom.ticks_per_rev * geom.gear / (2 * math.pi * geom.wheel_radius_mm)
    odo = Odometry(pose=Pose(0.0, 0.0, 0.0))
    odo.update_ticks((0, 0, 0))
    d = 100.0 * per_mm * math.sqrt(3) / 2  # wheel 0 backwards, wheel 2 forwards
    pose = odo.update_ticks((int(round(-d)), 0, int(round(d))))
    assert (pose.x, pose.y, pose.phi_deg) == pytest.approx((100.0, 0.0, 0.0), abs=0.01)


def test_odometry_reset_takes_new_reference():
    odo = Odometry()
    odo.update_ticks((1000, 1000, 1000))
    odo.reset(Pose(5.0, 6.0, 7.0))
    assert odo.update_ticks((5000, 0, 0)) == Pose(5.0, 6.0, 7.0)
