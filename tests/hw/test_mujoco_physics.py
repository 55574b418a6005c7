"""`sim.physics: mujoco`: the base's motion from MuJoCo's physics, checked against
Newton's laws worked by hand (11 kg, three wheels whose forces along any direction add up
to 1.5 of one wheel's, each clipped to m·a_traction/1.5)."""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np
import pytest

from gridbt.errors import ConfigError
from gridbt.hw.interfaces import Pose
from gridbt.hw.sim.mjphysics import MASS_KG, MujocoBody, load_physics
from gridbt.hw.sim.settings import SimConfig
from gridbt.hw.sim.simulator import Simulator
from gridbt.world.grid import Grid

try:
    load_physics()
except ConfigError:
    pytest.skip("the mujoco package is not installed (gridbt[mujoco])", allow_module_level=True)


def test_the_body_follows_wheels_that_stay_within_the_traction():
    """Wheels ramped to 400 mm/s at 1000 mm/s² (under the 1500 traction), held 2 s: the
    body goes where the wheels do, straight ahead (north), but for the tyres' slip while
    accelerating (each wheel pushes 11 kg × 1 m/s² / √3 = 6.4 N at 3000 N per m/s: 2 mm/s
    for 0.4 s, about a millimetre)."""
    body = MujocoBody(Pose(0.0, 0.0, 90.0), traction_mm_s2=1500.0)
    wheel_mm = 0.0
    dt = 0.01
    for i in range(240):
        v = min(400.0, 1000.0 * (i + 0.5) * dt)
        pose, mean = body.step(np.array([v, 0.0, 0.0]), dt)
        wheel_mm += v * dt
    assert 0.0 < wheel_mm - pose.y < 2.0
    assert abs(pose.x) < 1e-6 and pose.phi_deg == pytest.approx(90.0, abs=1e-6)
    assert mean[0] == pytest.approx(400.0, abs=0.5)


@pytest.mark.parametrize(("vx", "vy", "accel"), [(1000.0, 0.0, 1500.0),
                                                  (0.0, 1000.0, 1500.0 * 2 / math.sqrt(3))])
def test_wheels_asking_more_than_the_traction_slip(vx, vy, accel):
    """Wheels jumped to 1000 mm/s: each pushes its friction limit F = 11 kg × 1.5 m/s² / √3
    = 9.5 N. Forward the wheels at 60° and 300° push, each cos 30° of F along the way:
    √3 F = 16.5 N, a = 1.5 m/s²; sideways all three (1 + 2 × cos 60° = 2 F): 1.73 m/s². After
    0.2 s the body does 300 (346) mm/s and has gone 30 (35) mm; the wheels do 1000."""
    body = MujocoBody(Pose(0.0, 0.0, 0.0), traction_mm_s2=1500.0)
    for _ in range(20):
        pose, mean = body.step(np.array([vx, vy, 0.0]), 0.01)
    along = mean[0] if vx else mean[1]
    assert along == pytest.approx(accel * 0.195, rel=0.02)   # the last step's mean
    assert (pose.x if vx else pose.y) == pytest.approx(0.5 * accel * 0.2 ** 2, rel=0.02)
    assert MASS_KG == 11.0


def test_turning_in_place_turns_about_the_centre():
    """Ramped to 90 deg/s at 900 deg/s² and held: the body turns what the wheels turn (but
    for the tyres' slip while the turn accelerates, a few tenths of a degree), its centre
    stays."""
    body = MujocoBody(Pose(500.0, 200.0, 0.0), traction_mm_s2=1500.0)
    rates = [min(90.0, 900.0 * (i + 0.5) * 0.01) for i in range(100)]
    for w in rates:
        pose, _ = body.step(np.array([0.0, 0.0, w]), 0.01)
    assert pose.phi_deg == pytest.approx(sum(rates) * 0.01, abs=0.5)
    assert math.hypot(pose.x - 500.0, pose.y - 200.0) < 1.0


def test_the_simulator_moves_by_mujoco_and_odometry_counts_the_wheels():
    """Driven forward 1 s at 300 mm/s through the simulator's motors: the true pose is
    MuJoCo's; odometry without errors reads a few mm more than it went (the motors start at
    up to 2000 mm/s², past the 1500 the floor holds: the wheels slip until the body has
    caught up), and with `odo_scale_error: 0.2` reads 20 % long while the body goes as
    far."""
    def drive(odo_scale_error: float) -> tuple[float, float]:
        body = dataclasses.replace(SimConfig().body, odo_scale_error=odo_scale_error,
                                   wheel_scale_sigma=0.0, slip_sigma=0.0,
                                   heading_drift_deg_per_m=0.0)
        cfg = dataclasses.replace(SimConfig(), physics="mujoco", body=body)
        sim = Simulator(cfg, Grid.from_layout(1, 3, 1000.0), Pose(0.0, 0.0, 0.0))
        try:
            for _ in range(20):
                sim.base.set_velocity(300.0, 0.0, 0.0)
                sim.clock.advance(0.05)
            true = sim.true_pose()
            assert abs(true.y - sim.start_pose.y) < 1.0 and abs(true.phi_deg) < 0.1
            return true.x - sim.start_pose.x, sim.read().odometry.x
        finally:
            sim.close()

    true, odo = drive(0.0)
    assert 200.0 < true < 300.0 and 0.0 < odo - true < 8.0
    true_long, odo_long = drive(0.2)
    assert true_long == pytest.approx(true, abs=0.5)
    assert odo_long == pytest.approx(1.2 * odo, rel=0.005)


def test_missing_mujoco_names_the_physics_key(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(ConfigError, match=r"sim\.physics: .*pip install 'gridbt\[mujoco\]'"):
        load_physics()
