"""Low light without a cliff (issue #24.6): the frame is brightened to a floor level before
the tape is looked for, so the tape is found (and placed as well) down to a fifth of the
light; darker than the camera can see in, the line is lost as `too dark` with the level."""

from __future__ import annotations

import numpy as np
import pytest

from gridbt.perception.detector import detect_line, floor_level
from gridbt.perception.observation import VisionConfig
from tests.perception.test_vision import CAM, frame, place


@pytest.mark.parametrize("brightness", [1.0, 0.6, 0.4, 0.35, 0.3, 0.25, 0.2])
def test_the_tape_is_found_and_placed_down_to_a_fifth_of_the_light(brightness):
    rng = np.random.default_rng(int(brightness * 100))
    errors = []
    for _ in range(12):
        offset, heading = rng.uniform(-60, 60), rng.uniform(-10, 10)
        img = frame(place(offset, heading, rng.uniform(-800, 800)), rng, noise_std=3,
                    brightness=brightness)
        obs = detect_line(img, CAM)
        assert not obs.lost, (brightness, obs.reason)
        errors.append(abs(obs.offset_mm - offset))
    assert max(errors) <= 6.0, (brightness, max(errors))


def test_without_the_normalisation_the_cliff_is_there():
    rng = np.random.default_rng(3)
    img = frame(place(20.0, 3.0), rng, noise_std=3, brightness=0.3)
    assert detect_line(img, CAM, VisionConfig(exposure_level=0)).lost
    assert not detect_line(img, CAM).lost


def test_too_dark_names_the_level():
    rng = np.random.default_rng(4)
    img = frame(place(0.0, 0.0), rng, noise_std=3, brightness=0.12)
    obs = detect_line(img, CAM)
    assert obs.lost and obs.reason.startswith("too dark (floor level ")
    assert obs.level == pytest.approx(floor_level(img))
    assert obs.level < VisionConfig().min_level


@pytest.mark.slow
def test_the_lab_mission_at_a_quarter_of_the_light_and_too_dark_below():
    """Lab A→I at 0.25 of the light lands (before: `line lost` below ~0.4); at 0.15 the
    run ends `too dark` with the floor's level, not `line lost`."""
    from gridbt.app.runner import RunOptions, run_mission
    from gridbt.mission.loading import load_mission
    from tests.conftest import ROOT

    lab = ROOT / "missions" / "lab_a_to_i.yaml"
    summary, _ = run_mission(load_mission(lab, ["sim.camera.brightness=0.25", "sim.seed=1"]),
                             RunOptions())
    assert summary.status == "SUCCESS" and summary.to_json()["final_error_mm"] <= 20.0
    summary, _ = run_mission(load_mission(lab, ["sim.camera.brightness=0.15", "sim.seed=1"]),
                             RunOptions())
    assert summary.reason == "too dark" and "floor level" in summary.to_json()["detail"]
