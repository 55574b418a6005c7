"""The camera's delay measured on the move (issue #24.3): the tape's direction in each
frame against odometry, placed at the candidate exposure times; the delay that makes the
line stand still is the one taken, once sharp and once the body turned in those frames."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gridbt.app.runner import RunOptions, run_mission
from gridbt.control.frame_delay import PRIOR_S, FrameDelay
from gridbt.hw.interfaces import Pose
from gridbt.mission.loading import load_mission
from tests.conftest import ROOT


def _turn_then_drive(true_delay_s: float, *, turn: bool = True, seed: int = 0,
                     noise_deg: float = 0.3) -> FrameDelay:
    """A body that ends a 90° turn (trapezoid at 180°/s) and drives on along the tape,
    steering a little; frames every 0.23 s show the tape (world direction 0°) as seen at
    their true exposure, stamped `true_delay_s` before it; odometry every 50 ms."""
    rng = np.random.default_rng(seed)
    fd = FrameDelay("auto")

    def heading(t: float) -> float:          # odometry = truth here, deg
        if turn and t < 1.0:
            return 90.0 * (1.0 - min(1.0, max(0.0, t - 0.25) / 0.75)) ** 2
        return 2.0 * math.sin(2.0 * t)       # steering on the tape

    frames = [0.23 * k + 0.01 for k in range(40)]
    for i in range(-20, 200):          # at rest from -1 s, turning from 0.25 s
        t = i * 0.05
        fd.note_odometry(t, Pose(600.0 * t, 0.0, heading(t)))
        for exposed in [f for f in frames if t - 0.05 < f + 0.2 <= t   # arrives 0.2 s on
                        and abs(heading(f)) < 40.0]:      # the tape ahead is in view
            h = math.radians(-heading(exposed) + rng.normal(0.0, noise_deg))
            fd.note_line(exposed - true_delay_s, t, np.array([400.0, 0.0]),
                         np.array([math.cos(h), math.sin(h)]))
    return fd


@pytest.mark.parametrize("true_ms", [40.0, -190.0, 150.0])
def test_the_end_of_a_turn_measures_the_delay(true_ms):
    est = _turn_then_drive(true_ms / 1000.0).estimate()
    assert est.best_ms == pytest.approx(true_ms, abs=15.0)
    # taken where it rejects the snapshot's 40 ms; at 40 ms they stand
    assert est.measured == (true_ms != 40.0)
    assert est.delay_ms == pytest.approx(true_ms, abs=15.0)


def test_a_gently_steered_run_keeps_the_snapshot_delay_until_it_can_tell():
    est = _turn_then_drive(-0.19, turn=False).estimate()
    assert not est.measured and est.delay_ms == pytest.approx(PRIOR_S * 1000.0)


def test_a_fixed_delay_is_kept():
    fd = FrameDelay(-120.0)
    fd.note_odometry(0.0, Pose(0.0, 0.0, 0.0))
    fd.note_line(0.0, 0.1, np.array([400.0, 0.0]), np.array([1.0, 0.0]))
    assert fd.delay_s == pytest.approx(-0.12) and not fd.estimate().measured
    assert fd.exposed_at(1.0) == pytest.approx(0.88)


@pytest.mark.slow
@pytest.mark.parametrize("stamp", ["request", "arrival"])
def test_the_measured_delay_matches_the_simulators_within_a_third(stamp):
    """Against the simulator's own exposure times: the lab mission on seed 1, frames
    stamped at the request (the camera exposes ~40 ms later) or on arrival (~190 ms
    earlier); the summary's `frame_delay_ms` within a third of the true median delay
    (measured, for the arrival stamps: the request's 40 ms may stand unmeasured), and
    the run lands (arrival stamps at 230 ms used to end SUCCESS 63 mm off)."""
    mission = load_mission(ROOT / "missions" / "lab_a_to_i.yaml",
                           [f"sim.camera.stamp={stamp}", "sim.seed=1"])
    summary, ex = run_mission(mission, RunOptions())
    cam = ex.context.camera                 # the simulator's frames: exposed, and stamped
    captured = [s.capture_t - cam.stamp(s) for s in cam.shots() if s.pose is not None]
    assert len(captured) >= 30
    true_ms = 1000.0 * float(np.median(captured))
    j = summary.to_json()
    if stamp == "arrival":   # the snapshot's 40 ms until measured would be 230 ms wrong
        assert j["frame_delay"]["measured"], j["frame_delay"]
    assert abs(j["frame_delay_ms"] - true_ms) <= abs(true_ms) / 3.0, (j["frame_delay"], true_ms)
    assert summary.status == "SUCCESS" and j["final_error_mm"] <= 20.0, j


def test_a_slow_camera_slows_the_approach_until_two_frames_see_the_stop():
    """A frame every 2 s: the stop's crossing counts from 600 mm ahead down to the view's
    near edge (250 mm): 350 mm in three frame intervals, 58 mm/s, from 600 mm before the
    stop; a frame every 0.23 s leaves the configured 300 mm/s over 380 mm."""
    from gridbt.control.config import ControlConfig
    from gridbt.control.regulation import camera_approach, landing_speed

    cfg = ControlConfig()
    assert camera_approach(cfg, 0.23) == (300.0, 380.0)
    assert camera_approach(cfg, None) == (300.0, 380.0)
    v, zone = camera_approach(cfg, 2.0)
    assert v == pytest.approx(350.0 / 6.0) and zone == 600.0
    assert landing_speed(cfg, 590.0, 0.0, frame_interval_s=2.0) <= 350.0 / 6.0 + 1e-9
    assert landing_speed(cfg, 590.0, 0.0, frame_interval_s=0.23) > 300.0
