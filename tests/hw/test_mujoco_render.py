"""The MuJoCo renderer (`sim.renderer: mujoco`): gridbt's detector on frames made by an
image formation gridbt did not write, judged against ground truth."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

from gridbt.errors import ConfigError
from gridbt.hw.interfaces import Pose
from gridbt.hw.sim.mjrender import MujocoFloor, load_mujoco
from gridbt.hw.sim.settings import FloorSpec, SimConfig
from gridbt.perception.camera import load_default
from gridbt.perception.detector import detect_line

try:
    load_mujoco()       # the headless GL is chosen before mujoco is imported
except ConfigError:
    pytest.skip("the mujoco package is not installed (gridbt[mujoco])", allow_module_level=True)

CAM = load_default()
NORTH = np.array([[[0.0, -3000.0], [0.0, 4000.0]]])   # the followed tape: world x = 0


def place(offset: float, heading: float) -> Pose:
    """The robot pose that sees the tape (world x = 0, running north) at `offset` (left +,
    perpendicular) and `heading` (tape direction relative to robot forward, CCW +)."""
    h = math.radians(heading)
    return Pose(offset / math.cos(h), 0.0, 90.0 - heading)


@pytest.fixture(scope="module")
def scene():
    floor = FloorSpec(seed=3)          # the lab's worn tape (fade 0.1) and its light
    sc = MujocoFloor(floor, NORTH)
    yield sc
    sc.close()


def test_detector_reads_mujoco_frames_to_3_mm_and_half_a_degree(scene):
    rng = np.random.default_rng(27)
    errors = []
    for offset in (-40.0, -20.0, 0.0, 20.0, 40.0):
        for heading in (-10.0, -5.0, 0.0, 5.0, 10.0):
            img = scene.render_view(CAM, place(offset, heading), rng=rng, noise_std=3.0)
            obs = detect_line(img, CAM)
            assert obs.offset_mm is not None and obs.heading_deg is not None, (offset, heading)
            errors.append((abs(obs.offset_mm - offset), abs(obs.heading_deg - heading)))
    err = np.array(errors)
    assert err[:, 0].max() <= 3.0, f"worst offset error {err[:, 0].max():.2f} mm"
    assert err[:, 1].max() <= 0.5, f"worst heading error {err[:, 1].max():.2f} deg"


def test_the_frame_is_the_true_cameras_view(scene):
    """A floor point projected by the camera model lands where MuJoCo drew it: a short
    cross piece of tape 500 mm ahead is seen by the detector as a crossing there."""
    cross = np.array([[[-300.0, 500.0], [300.0, 500.0]]])
    sc = MujocoFloor(FloorSpec(seed=1, tape_fade=0.0), np.concatenate([NORTH, cross]))
    try:
        obs = detect_line(sc.render_view(CAM, Pose(0.0, 0.0, 90.0)), CAM)
    finally:
        sc.close()
    assert obs.crossing_seen and obs.crossing_distance_mm is not None
    assert abs(obs.crossing_distance_mm - 500.0) <= 15.0


def test_a_moving_robot_is_rendered_at_several_instants(scene):
    still = scene.frame(CAM, place(0, 0))
    n = scene.rendered
    moving = scene.frame(CAM, place(0, 0), motion=(300.0, 0.0, 20.0), exposure_ms=20.0,
                         rolling_shutter_ms=30.0)
    assert scene.rendered - n == 6          # top, middle, bottom rows x two exposure taps
    assert float(np.abs(moving - still).mean()) > 0.5


def test_simulator_selects_the_renderer_and_draws_the_same_tape():
    from gridbt.hw.sim.simulator import Simulator
    from gridbt.world.grid import Grid

    grid = Grid.from_layout(1, 3, 1000.0)
    cfg = dataclasses.replace(SimConfig(), renderer="mujoco")
    sim = Simulator(cfg, grid, Pose(0.0, 0.0, 0.0))
    try:
        assert type(sim.camera._scene).__name__ == "MujocoFloor"
        obs = detect_line(sim.camera.render_at(0.0, Pose(100.0, 0.0, 0.0), 0), sim.camera_model)
        assert obs.offset_mm is not None and abs(obs.offset_mm) < 15.0
    finally:
        sim.close()


def test_missing_mujoco_is_one_line_naming_the_extra():
    """`gridbt run` on `sim.renderer: mujoco` without the package: exit 2, one line."""
    code = ("import sys; sys.modules['mujoco'] = None\n"
            "from gridbt.cli.main import main\n"
            "sys.exit(main(['run', 'missions/lab_a_to_i.yaml', '--set', "
            "'sim.renderer=mujoco']))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gridbt: error: "), out.stderr
    assert "pip install 'gridbt[mujoco]'" in lines[0]


def test_missing_mujoco_message_is_a_config_error(monkeypatch):
    from gridbt.hw.sim import mjrender

    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(ConfigError, match=r"pip install 'gridbt\[mujoco\]'"):
        mjrender.load_mujoco()
