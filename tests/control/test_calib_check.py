"""The calibration's self-check (issue #24.2): the camera's height and pitch error found
from the sightings of the crossings on the way, against sightings made by a moved camera
(as the simulator renders) and against the simulator's own settings."""

from __future__ import annotations

import numpy as np
import pytest

from gridbt.app.runner import RunOptions, run_mission
from gridbt.control.calib_check import CalibrationCheck
from gridbt.mission.loading import load_mission
from gridbt.perception.camera import load_default
from tests.conftest import ROOT


def _sightings(height_mm: float, pitch_deg: float, node_mm: float = 1000.0,
               noise_mm: float = 0.0, seed: int = 0) -> list[tuple[float, float]]:
    """Where the run stood and the distance the calibrated camera reports for a crossing at
    `node_mm`, seen by the true camera (the calibration moved by the errors) from 600 to
    250 mm before it."""
    rng = np.random.default_rng(seed)
    cal = load_default()
    true = cal.moved(pitch_deg=pitch_deg, shift_mm=(0.0, 0.0, height_mm))
    out = []
    for s in node_mm - np.arange(600.0, 249.0, -70.0):
        uv = true.project_many(np.array([[node_mm - s, 0.0]]))
        d = float(cal.unproject_many(uv)[0, 0]) + rng.normal(0.0, noise_mm)
        if np.isfinite(d) and 200.0 <= d <= 620.0:
            out.append((float(s), d))
    return out


@pytest.mark.parametrize("height, pitch", [(40.0, 0.0), (-40.0, 0.0), (0.0, 4.0), (20.0, -3.0)])
def test_the_error_that_makes_the_sightings_agree_is_found(height, pitch):
    cc = CalibrationCheck(load_default())
    for k in range(3):
        cc.add_node(_sightings(height, pitch, 1000.0 * (k + 1), noise_mm=0.5, seed=k))
    est = cc.estimate()
    assert est.sound and est.correcting, est
    assert est.height_mm == pytest.approx(height, abs=8.0)
    assert est.pitch_deg == pytest.approx(pitch, abs=1.0)
    # the corrected distances are the true ones
    s, d = _sightings(height, pitch)[0]          # the node at 1000 mm
    assert cc.correct(d) == pytest.approx(1000.0 - s, abs=5.0)


def test_a_sound_camera_is_left_alone_and_one_far_off_is_named():
    cc = CalibrationCheck(load_default())
    for k in range(4):
        cc.add_node(_sightings(0.0, 0.0, 1000.0 * (k + 1)))
    assert cc.estimate().height_mm == pytest.approx(0.0, abs=5.0)
    assert cc.estimate().off() is None
    cc = CalibrationCheck(load_default())
    for k in range(4):
        cc.add_node(_sightings(72.0, 0.0, 1000.0 * (k + 1)))
    est = cc.estimate()
    assert not est.correcting and cc.correct(300.0) == 300.0
    assert est.off() is not None and "height" in est.off()


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_the_height_error_matches_the_simulators_within_a_third(seed):
    """The simulator's camera 40 mm higher than calibrated (its other errors at the lab
    day's, its focal length exact): the summary's `calibration_check` within a third of the
    40 mm, and the run lands (before the self-check: SUCCESS 53-63 mm short)."""
    mission = load_mission(ROOT / "missions" / "lab_a_to_i.yaml", [
        "sim.camera.height_error_mm=40", "sim.camera.focal_error=0", f"sim.seed={seed}"])
    summary, _ = run_mission(mission, RunOptions())
    j = summary.to_json()
    check = j["calibration_check"]
    assert check["sound"], check
    assert abs(check["height_error_mm"] - 40.0) <= 40.0 / 3.0, check
    assert summary.status == "SUCCESS" and j["final_error_mm"] <= 20.0, j
