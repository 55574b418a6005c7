"""The simulator: clock, body, odometry errors, sensors, battery, camera timing and faults."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gridbt.app.compose import make_simulator, sim_warnings
from gridbt.config import schema
from gridbt.errors import BaseError, CameraError, ConfigError
from gridbt.hw.interfaces import Base, Camera, Clock, Pose
from gridbt.hw.sim.simulator import (
    IR_CURVE_M,
    IR_CURVE_V,
    Obstacle,
    SimClock,
    SimConfig,
    Simulator,
    cross_track_mm,
    ir_distance_m,
    ir_voltage,
    tape_segments,
)
from gridbt.mission.loading import load_mission
from gridbt.perception.camera import default_calibration_path
from gridbt.perception.detector import detect_line
from gridbt.world.grid import Grid
from tests.conftest import LAB

MISSION = LAB


def sim_with(*overrides: str) -> Simulator:
    return make_simulator(load_mission(MISSION, list(overrides)))


def drive(sim: Simulator, vx: float, vy: float, omega: float, seconds: float,
          tick: float = 0.05) -> None:
    """Hold a set-point for `seconds`, refreshing it every tick like an executive."""
    end = sim.clock.now() + seconds
    while sim.clock.now() < end - 1e-9:
        sim.base.set_velocity(vx, vy, omega)
        sim.clock.sleep_until(min(end, sim.clock.now() + tick))


# ----- clock and protocols ------------------------------------------------------------
def test_protocols_and_clock():
    sim = sim_with()
    assert isinstance(sim.base, Base) and isinstance(sim.camera, Camera)
    assert isinstance(sim.clock, Clock)
    c = SimClock()
    seen = []
    c.attach(seen.append)
    c.sleep_until(1.5)
    c.advance(0.5)
    c.step(0.25)
    c.sleep_until(1.0)            # the past: nothing happens
    assert c.now() == pytest.approx(2.25) and seen == [1.5, 2.0, 2.25]


@pytest.mark.hil  # asserts on wall time
def test_runs_far_faster_than_real_time():
    import time

    sim = sim_with()
    t = time.perf_counter()
    drive(sim, 100, 0, 0, 20.0)
    assert time.perf_counter() - t < 5.0
    assert sim.clock.now() == pytest.approx(20.0)


# ----- body ---------------------------------------------------------------------------
def test_velocity_response_and_limits():
    sim = sim_with("sim.body.curve_noise_deg_per_m=0", "sim.body.side_slip=0",
                   "sim.node_jitter_mm=0")
    drive(sim, 200, 0, 0, 0.1)
    v_early = sim.truth.velocity.vx
    assert 100 < v_early < 200          # first-order response, tau 0.1 s
    drive(sim, 200, 0, 0, 1.9)
    p = sim.true_pose()
    assert p.x == pytest.approx(0.0, abs=1e-6)
    assert p.y == pytest.approx(200 * 2.0 - 200 * 0.1, abs=3.0)   # lag costs v·tau
    drive(sim, 5000, 0, 0, 2.0)
    assert sim.truth.velocity.vx == pytest.approx(1000.0, rel=1e-3)   # speed limit


def test_watchdog_stops_unrefreshed_setpoint():
    sim = sim_with()
    sim.base.set_velocity(200, 0, 0)
    sim.clock.advance(2.0)              # nobody refreshes the set-point
    y = sim.true_pose().y
    assert y < 200 * 0.6                # moved for ~watchdog_s, then stopped
    assert sim.truth.velocity.vx == pytest.approx(0.0, abs=1e-3)


def test_odometry_differs_from_truth():
    sim = sim_with()
    drive(sim, 300, 0, 0, 3.0)
    drive(sim, 0, 0, 0, 0.5)
    t, o = sim.true_pose(), sim.odometry.pose
    dist_t = math.hypot(t.x, t.y)
    dist_o = math.hypot(o.x, o.y)
    assert 1.0 < dist_o / dist_t < 1.03            # 1 % scale error, wheel errors and slip
    assert math.hypot(t.x - o.x, t.y - o.y) > 3.0
    assert abs(sim.base.read().odometry.phi_deg - t.phi_deg) > 0.01


def test_bad_setpoint_and_closed_base():
    sim = sim_with()
    with pytest.raises(BaseError, match="finite"):
        sim.base.set_velocity(float("nan"), 0, 0)
    sim.close()
    sim.base.close()
    with pytest.raises(BaseError):
        sim.base.set_velocity(1, 0, 0)
    sim.camera.close()
    with pytest.raises(CameraError):
        sim.camera.grab()


# ----- obstacles, bumper, IR -------------------------------------------------------------
def test_ir_curve_round_trip_and_clamps():
    d = np.linspace(0.04, 0.41, 40)
    assert ir_distance_m(ir_voltage(d)) == pytest.approx(d, abs=1e-9)
    assert ir_distance_m(IR_CURVE_V) == pytest.approx(IR_CURVE_M)
    assert ir_distance_m(0.1) == pytest.approx(0.41)       # nothing in range
    assert ir_distance_m(3.0) == pytest.approx(0.04)
    assert ir_voltage(1.0) < 0.3


def test_obstacle_geometry():
    box = Obstacle("box", (0.0, 0.0), size_mm=(200.0, 100.0))
    assert box.distance_mm(300.0, 0.0) == pytest.approx(200.0)
    assert box.distance_mm(0.0, 0.0) < 0
    assert box.ray_mm(-500.0, 0.0, 1.0, 0.0) == pytest.approx(400.0)
    assert box.ray_mm(-500.0, 200.0, 1.0, 0.0) == math.inf
    cyl = Obstacle("cylinder", (0.0, 1000.0), radius_mm=100.0, appear_s=2.0, leave_s=5.0)
    assert cyl.ray_mm(0.0, 0.0, 0.0, 1.0) == pytest.approx(900.0)
    assert not cyl.active(1.0) and cyl.active(2.0) and not cyl.active(5.0)


@pytest.mark.parametrize("data, key", [
    ({"shape": "box", "center_mm": [0, 0]}, "size_mm"),
    ({"shape": "cylinder", "center_mm": [0, 0]}, "radius_mm"),
    ({"shape": "cone", "center_mm": [0, 0]}, "shape"),
    ({"shape": "cylinder", "center_mm": [0, 0], "radius_mm": 50, "appear_s": 3,
      "leave_s": 1}, "leave_s"),
])
def test_obstacle_config_errors(data, key):
    with pytest.raises(ConfigError, match=key):
        schema.load(Obstacle, data, "sim.obstacles[0]")


def test_bumper_ir_and_timed_obstacle():
    sim = sim_with("sim.obstacles=[{shape: cylinder, center_mm: [0, 600], radius_mm: 100, "
                   "appear_s: 1.0}]", "sim.node_jitter_mm=0")
    assert sim.base.read().distances_m[0] == pytest.approx(0.41)   # not there yet
    sim.clock.advance(1.0)
    d0 = sim.base.read().distances_m
    assert d0[0] == pytest.approx(0.315, abs=0.03)    # 600 − 185 − 100 = 315 mm ahead
    drive(sim, 200, 0, 0, 4.0)
    r = sim.base.read()
    assert r.bumper and sim.collided
    assert sim.true_pose().y == pytest.approx(600 - 100 - 185, abs=2.0)   # stopped at contact
    assert r.distances_m[0] < 0.06
    assert all(d > 0.3 for d in r.distances_m[2:8])   # the sides and the back see nothing


# ----- battery ------------------------------------------------------------------------------
def test_battery_drains_and_scheduled_drop():
    sim = sim_with("sim.battery.noise_v=0", "sim.battery.motion_drain_v_per_km=100",
                   "sim.battery.drop_at_s=5", "sim.battery.drop_to_v=17.5")
    v0 = sim.base.read().battery_v
    drive(sim, 400, 0, 0, 2.5)
    v1 = sim.base.read().battery_v
    assert v0 - v1 == pytest.approx(100 * 0.001 * 0.96, rel=0.1)    # ~0.96 m driven
    sim.clock.advance(3.0)
    assert sim.base.read().battery_v == pytest.approx(17.5)


# ----- camera -----------------------------------------------------------------------------
def test_camera_timing_never_blocks():
    sim = sim_with("sim.camera.spike_prob=0.2")
    f0 = sim.camera.grab()
    assert f0.seq == 0 and f0.stamp < 0 and f0.image.shape == (120, 160, 3)
    seqs, lat = [f0.seq], []
    for _ in range(400):
        sim.clock.advance(0.02)
        f = sim.camera.grab()
        assert f.stamp <= sim.clock.now() - 0.2 + 1e-9         # always at least the latency old
        if f.seq != seqs[-1]:
            assert f.seq > seqs[-1]
            seqs.append(f.seq)
    sched = sim.camera.schedule()
    lat = np.array([r - c for _, c, r, _ in sched])
    typical = lat[lat < 0.3]
    assert typical.min() >= 0.21 - 1e-9 and typical.max() <= 0.25 + 1e-9
    assert np.any(np.abs(lat - 0.48) < 0.021)                  # spikes ~480 ms
    assert 25 < len(seqs) < 40                                 # ~4 frames per second for 8 s


def test_dropped_frames_are_never_delivered():
    sim = sim_with("sim.camera.drop_prob=0.4")
    got = set()
    for _ in range(500):
        sim.clock.advance(0.02)
        got.add(sim.camera.grab().seq)
    dropped = {k for k, _, _, d in sim.camera.schedule() if d}
    assert dropped and not (got & dropped)


def test_frames_go_through_detect_line_and_match_truth():
    sim = sim_with("sim.node_jitter_mm=0", "sim.start_error=[0, 20, 0]")
    obs = detect_line(sim.camera.grab().image, sim.camera_model)
    assert not obs.lost
    assert obs.offset_mm == pytest.approx(-20.0, abs=2.0)   # robot 20 mm left: tape to its right
    assert obs.heading_deg == pytest.approx(0.0, abs=1.0)


def test_covered_camera_dim_and_tape_gap():
    sim = sim_with("sim.faults.camera_covered=[[1.0, 2.0]]", "sim.node_jitter_mm=0")
    assert not detect_line(sim.camera.grab().image, sim.camera_model).lost
    sim.clock.advance(1.5)
    f = sim.camera.grab()
    assert 1.0 <= f.stamp < 2.0
    assert f.image.mean() < 20                                  # lens covered
    assert detect_line(f.image, sim.camera_model).lost
    # a gap over the look-ahead rows (390-540 mm ahead of the start): no tape there
    sim2 = sim_with("sim.faults.tape_gaps=[{edge: [A, D], from_mm: 250, to_mm: 700}]",
                    "sim.node_jitter_mm=0")
    assert detect_line(sim2.camera.grab().image, sim2.camera_model).lost
    sim3 = sim_with("sim.faults.tape_gaps=[{edge: [A, D], from_mm: 600, to_mm: 700}]",
                    "sim.node_jitter_mm=0")
    assert not detect_line(sim3.camera.grab().image, sim3.camera_model).lost
    with pytest.raises(ConfigError, match="tape_gaps"):
        sim_with("sim.faults.tape_gaps=[{edge: [A, X], from_mm: 1, to_mm: 2}]")


def test_brightness_fault_changes_image():
    a = sim_with("sim.camera.brightness_jitter=0").camera.grab().image.mean()
    b = sim_with("sim.camera.brightness_jitter=0",
                 "sim.faults.camera_dim=[[-1, 5, 0.5]]").camera.grab().image.mean()
    assert b == pytest.approx(a * 0.5, rel=0.1)


# ----- seeds, config, factory -----------------------------------------------------------
def _trace(seed: int) -> list:
    sim = sim_with(f"sim.seed={seed}")
    out = []
    for k in range(60):
        sim.base.set_velocity(250, 10 * math.sin(k / 5), 20 * math.cos(k / 7))
        sim.clock.advance(0.05)
        r = sim.base.read()
        f = sim.camera.grab()
        out.append((r.odometry, r.distances_m, r.battery_v, f.seq, f.stamp,
                    float(f.image.mean()), sim.true_pose()))
    return out


def test_same_seed_same_run_other_seed_differs():
    a, b, c = _trace(7), _trace(7), _trace(8)
    assert a == b
    assert a != c


def test_sim_section_overrides_and_defaults():
    m = load_mission(MISSION, ["sim.camera.latency_ms=400", "sim.body.tau_s=0.2"])
    assert m.sim.camera.latency_ms == 400 and m.sim.body.tau_s == 0.2
    sched = make_simulator(m).camera.schedule()
    assert 0.38 <= sched[1][2] - sched[1][1] <= 0.50
    with pytest.raises(ConfigError, match="sim.camera.latency_ms"):
        load_mission(MISSION, ["sim.camera.latency_ms=-5"])
    with pytest.raises(ConfigError, match="sim.camera.latncy_ms"):
        load_mission(MISSION, ["sim.camera.latncy_ms=5"])
    cfg = SimConfig()
    import dataclasses

    for sec in (cfg.body, cfg.camera, cfg.battery, cfg.sensors, cfg.faults):
        for f in dataclasses.fields(sec):
            assert f.metadata.get("doc"), f.name


def test_calibration_from_mission_or_default(tmp_path):
    m = load_mission(MISSION)
    assert m.calibration is None
    assert make_simulator(m).camera_model.source == str(default_calibration_path())
    assert default_calibration_path().is_file()
    calib = tmp_path / "cam.yaml"
    calib.write_text(default_calibration_path().read_text())
    mission = tmp_path / "m.yaml"
    text = MISSION.read_text().replace("grids/lab3x3.yaml",
                                       str(MISSION.parent / "grids" / "lab3x3.yaml"))
    mission.write_text(text + "\ncalibration: cam.yaml\n")
    m2 = load_mission(mission)
    assert make_simulator(m2).camera_model.source == str(calib.resolve())


def test_tape_segments_and_cross_track():
    g = Grid.from_layout(3, 3)
    segs = tape_segments(g)
    assert segs.shape == (12, 2, 2)
    assert cross_track_mm(Pose(-5.0, 400.0, 90), (0, 0), (0, 1000)) == pytest.approx(5.0)
    assert cross_track_mm((5.0, 400.0), (0, 0), (0, 1000)) == pytest.approx(-5.0)


def test_lookahead_warning_for_the_mission():
    assert sim_warnings(load_mission(MISSION)) == []
    bad = sim_warnings(load_mission(MISSION, ["control.latency_compensation=false",
                                              "control.speed_mm_s=400",
                                              "control.lookahead_mm=200"]))
    assert len(bad) == 1 and "minimum stable lookahead" in bad[0]


@pytest.mark.hil  # asserts on wall time
def test_realtime_clock_paces_to_the_wall():
    import time

    c = SimClock(realtime=True)
    t = time.monotonic()
    c.sleep_until(0.2)
    c.sleep_until(0.3)
    assert time.monotonic() - t >= 0.29 and c.now() == pytest.approx(0.3)
