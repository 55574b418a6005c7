"""Node markers: the grid file's `markers:`, reading them in rendered frames (ground truth:
where the simulator put the robot), the start refused when they contradict it, the node
count re-localised, and the printed sheet."""

from __future__ import annotations

import dataclasses
import math
import re
import subprocess
import sys

import cv2
import numpy as np
import pytest
import yaml

from gridbt.app.start_check import check_start, start_from_marker
from gridbt.control.progress import RunProgress
from gridbt.control.relocalise import relocalise, rescale
from gridbt.errors import ConfigError, InputError
from gridbt.hw.interfaces import Pose, Velocity
from gridbt.hw.sim.settings import SimCameraConfig, SimConfig
from gridbt.hw.sim.simulator import Simulator
from gridbt.perception.markers import read_markers, robot_pose_from
from gridbt.world.grid import Grid
from gridbt.world.gridfile import grid_from_data, load_grid
from gridbt.world.marker_sheet import DPI, write_sheet
from tests.conftest import MISSIONS

LAB_MARKERS = MISSIONS / "grids" / "lab3x3_markers.yaml"


def lab_grid(markers: object) -> Grid:
    data = yaml.safe_load((MISSIONS / "grids" / "lab3x3.yaml").read_text())
    data["markers"] = markers
    return grid_from_data(data, "lab.yaml")


# ----- the grid file --------------------------------------------------------------------
def test_short_and_long_forms():
    g = lab_grid({"A": 0, "E": 4})
    assert g.markers is not None and g.markers.dictionary == "apriltag_36h11"
    a = g.markers.at("A")
    assert a is not None and a.id == 0 and a.side_mm == 150.0 and a.offset_mm == (105.0, 500.0)
    g = lab_grid({"dictionary": "apriltag_25h9", "side_mm": 60, "offset_mm": [50, 400],
                  "nodes": {"B": 3, "C": {"id": 4, "offset_mm": [-50, 400], "angle_deg": 90}}})
    c = g.markers.at("C")
    assert g.markers.dictionary == "apriltag_25h9" and c.side_mm == 60 and c.angle_deg == 90
    assert c.offset_mm == (-50.0, 400.0) and g.markers.at("B").offset_mm == (50.0, 400.0)
    # turned 90° counter-clockwise its top faces west: the top-left corner (as the code is
    # read) is the south-west one
    (x, y), *_ = c.corners_mm((0.0, 0.0))
    assert (x, y) == pytest.approx((-50 - 30, 400 - 30))


@pytest.mark.parametrize("markers,key,text", [
    ({"Z": 0}, "markers.Z", "no node 'Z'"),
    ({"A": 0, "B": 0}, "markers.B", "already node 'A'"),
    ({"A": 587}, "markers.A", "0-586"),
    ({"A": True}, "markers.A", "expected a code"),
    ({"nodes": {"A": 0}, "dictionary": "qr"}, "markers.dictionary", "unknown dictionary"),
    ({"nodes": {"A": 0}, "side_mm": 1}, "markers.side_mm", "5-2000"),
    ({"nodes": {"A": {"id": 1, "size": 3}}}, "markers.nodes.A.size", "unknown key"),
    ({"nodes": {"A": 0}, "offset": 1}, "markers.offset", "unknown key"),
    ([1, 2], "markers", "expected a mapping"),
])
def test_bad_markers_name_the_key(markers, key, text):
    with pytest.raises(ConfigError) as exc:
        lab_grid(markers)
    assert exc.value.key == key and text in exc.value.message
    assert str(exc.value).startswith("lab.yaml: ")


# ----- reading them ---------------------------------------------------------------------
def _sim(renderer: str = "gridbt", **kw: object) -> Simulator:
    cfg = dataclasses.replace(SimConfig(), renderer=renderer, **kw)
    return Simulator(cfg, load_grid(LAB_MARKERS), Pose(0.0, 0.0, 90.0))


EXACT_CAMERA = SimCameraConfig(pitch_error_deg=0.0, yaw_error_deg=0.0, roll_error_deg=0.0,
                               height_error_mm=0.0, offset_error_mm=(0.0, 0.0), focal_error=0.0)


@pytest.mark.parametrize("renderer", ["gridbt", "mujoco"])
@pytest.mark.parametrize("dx,dy,phi", [(0, 0, 90), (0, -150, 90), (20, -60, 88), (30, -120, 82)])
def test_a_marker_puts_the_robot_where_it_stands(renderer, dx, dy, phi):
    """The pose from the marker against the simulator's true pose, the camera mounted as
    calibrated and the nodes where the grid says (what is left is the reading)."""
    if renderer == "mujoco":
        _need_mujoco()
    sim = _sim(renderer, camera=EXACT_CAMERA, node_jitter_mm=0.0)
    try:
        truth = Pose(dx, dy, phi)
        seen = read_markers(sim.camera.render_at(0.0, truth, 1), sim.camera_model)
        assert [s.id for s in seen] == [0]
        grid = sim.grid
        assert grid is not None and grid.markers is not None
        pose = robot_pose_from(seen[0], grid.markers.by_id(0), grid.position("A"))
        assert pose is not None
        assert math.hypot(pose.x - truth.x, pose.y - truth.y) < 30.0
        assert abs(pose.phi_deg - truth.phi_deg) < 2.5
        assert seen[0].side_mm == pytest.approx(150.0, abs=4.0)
    finally:
        sim.close()


def _need_mujoco() -> None:
    from gridbt.hw.sim.mjrender import load_mujoco

    try:
        load_mujoco()
    except ConfigError:
        pytest.skip("the mujoco package is not installed (gridbt[mujoco])")


def test_no_marker_no_sighting():
    img = np.full((120, 160, 3), 200, np.uint8)
    assert read_markers(img) == []


# ----- the start ------------------------------------------------------------------------
def test_start_one_node_off_is_refused_before_moving_naming_the_marker():
    # start: B (facing N) while the robot stands on A: 1000 mm to the left of B
    cfg = dataclasses.replace(SimConfig(), start_error=(0.0, 1000.0, 0.0))
    grid = load_grid(LAB_MARKERS)
    sim = Simulator(cfg, grid, Pose(*grid.position("B"), 90.0))
    try:
        with pytest.raises(InputError, match=r"sees marker 0 \(node A\).*stands at A facing N, "
                                             r"not at B facing N"):
            check_start(grid, "B", 90.0, sim.camera, sim.camera_model)
        assert sim.distance_mm == 0.0 and sim.commanded == Velocity()
        # standing where the start says: the marker agrees
        fix = check_start(grid, "A", 90.0, sim.camera, sim.camera_model)
        assert fix is not None and fix.node == "A" and fix.marker.id == 0
    finally:
        sim.close()


#: B's marker laid 500 mm east of A, turned to face east: seen from A facing east
EAST_OF_A = {"nodes": {"A": 0, "B": {"id": 1, "offset_mm": [-500, -105], "angle_deg": -90}}}


def test_wrong_heading_is_refused():
    """Standing on A facing east (start says north): B's marker, laid 500 mm east of A
    (turned to face east), shows the robot where it stands."""
    grid = lab_grid(EAST_OF_A)
    sim = Simulator(SimConfig(), grid, Pose(0.0, 0.0, 0.0))
    try:
        with pytest.raises(InputError, match=r"sees marker 1 \(node B\).*stands at A facing E, "
                                             r"not at A facing N"):
            check_start(grid, "A", 90.0, sim.camera, sim.camera_model)
    finally:
        sim.close()


def test_from_marker_takes_the_heading_too():
    """`start: {from_marker: true}` standing on A facing east: B's marker gives A facing E
    (0°), snapped from the pose it reads."""
    grid = lab_grid(EAST_OF_A)
    sim = Simulator(SimConfig(), grid, Pose(0.0, 0.0, 0.0))
    try:
        node, heading, fix = start_from_marker(grid, sim.camera, sim.camera_model)
    finally:
        sim.close()
    assert (node, heading, fix.marker.id) == ("A", 0.0, 1)
    assert abs(fix.pose.phi_deg) < 3.0 and fix.node_distance_mm < 50.0


def test_cli_refuses_the_start_with_exit_2_and_one_line():
    out = subprocess.run([sys.executable, "-m", "gridbt", "run",
                          str(MISSIONS / "lab_markers.yaml"), "--set", "start.node=B",
                          "--set", "sim.start_error=[0,1000,0]"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith("gridbt: error: ") and "sees marker 0 (node A)" in last


# ----- the count ------------------------------------------------------------------------
def test_relocalise_moves_the_count_to_the_marked_node():
    p = RunProgress([1000.0] * 5)
    p.start(Pose(0.0, 0.0, 90.0))
    p.sightings[1].append((2010.0, 300.0))     # a crossing taken for node 1
    assert relocalise(p, 2, 3000.0, 400.0) is None          # the count agrees
    nodes_before = list(p.nodes_mm)
    fix = relocalise(p, 1, 3080.0, 400.0)   # the marker of node 1 says it is at 3080
    assert fix is not None and (fix.marked, fix.counted) == (1, 2)
    # by whole nodes: node 1 where the count had node 2 (its crossing), not the marker's 3080
    assert fix.shift_mm == pytest.approx(1000.0)
    assert p.nodes_mm[1] == pytest.approx(nodes_before[2])
    assert not any(p.sightings)


def test_relocalise_trusts_the_marker_over_a_count_reckoned_far_off():
    """The count's place for the marked node, reckoned five edges past its last crossing
    on odometry 20 % long, lies 270 mm from the marker's (more than the crossing window):
    the node goes where the marker says, so the crossings ahead fall where they count."""
    p = RunProgress([1000.0] * 14)
    p.start(Pose(0.0, 0.0, 90.0))
    p.sightings[6].append((7317.0, 300.0))  # node 5's crossing (at 6020 mm) taken for node 6
    p.nodes_mm = [n + 317.0 for n in p.nominal_mm]
    fix = relocalise(p, 9, 12047.0, 400.0)  # node 9's marker: 12047, the count's node 11
    assert fix is not None and (fix.marked, fix.counted) == (9, 11)
    assert p.nodes_mm[9] == pytest.approx(12047.0)
    assert p.nodes_mm[10] == pytest.approx(13047.0)     # until rescale() sets the spacing


def test_rescale_expects_the_nodes_ahead_at_the_odometrys_spacing():
    p = RunProgress([1000.0] * 6)
    p.start(Pose(0.0, 0.0, 90.0))
    grid_mm = [1000.0 * (i + 1) for i in range(6)]
    # odometry reads 20 % long: node 2 (3000 mm on the grid) seen at 3600 odometry mm
    relocalise(p, 2, 3600.0, 400.0)
    scale = rescale(p, 2, 3600.0, grid_mm)
    assert scale == pytest.approx(1.2)
    assert p.nodes_mm[3:] == pytest.approx([p.nodes_mm[2] + 1200.0 * k for k in (1, 2, 3)])
    assert rescale(p, 0, 1000.0, grid_mm) is None      # the first node: too near to tell


def test_the_arrival_evidence_reckons_at_the_scale_a_marker_measured():
    """Odometry 12 % long: node 0 (1000 mm on the grid) seen by its crossing at 1120, node
    1's marker at 2240 (the scale: 2240 / 2000 = 1.12), its crossing there too. Dead
    reckoning on the grid's 1000 mm puts node 1 at 2120, 120 mm off (more than the 90
    allowed): refused; at the scale the marker measured, 1120 odometry mm, it agrees."""
    from types import SimpleNamespace

    from gridbt.control.evidence import node_evidence

    p = RunProgress([1000.0, 1000.0])
    p.start(Pose(0.0, 0.0, 0.0))
    for x, d in ((620.0, 500.0), (770.0, 350.0)):           # node 0 at 1120
        p.update(Pose(x, 0.0, 0.0), SimpleNamespace(crossing_distance_mm=d))
    assert p.nodes_mm == pytest.approx([1120.0, 2120.0])
    assert rescale(p, 1, 2240.0, [1000.0, 2000.0]) == pytest.approx(1.12)
    for x, d in ((1740.0, 500.0), (1890.0, 350.0)):         # node 1 at 2240
        p.update(Pose(x, 0.0, 0.0), SimpleNamespace(crossing_distance_mm=d / 1.12))
    ev = node_evidence(p, 1, "G")
    assert ev.placed_mm == pytest.approx(2240.0, abs=1.0)
    assert ev.reckoned_mm == pytest.approx(2240.0, abs=1.0) and ev.unsure is None
    p.odometry_scale = 1.0                                  # no marker: the grid's 1000 mm
    ev = node_evidence(p, 1, "G")
    assert ev.reckoned_mm == pytest.approx(2120.0, abs=1.0)
    assert ev.unsure is not None and "dead reckoning disagree" in ev.unsure


# ----- the sheet ------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", ["png", "pdf"])
def test_sheet_prints_every_marker_at_true_size(tmp_path, suffix):
    grid = load_grid(LAB_MARKERS)
    assert grid.markers is not None
    files = write_sheet(grid.markers, tmp_path / f"sheet.{suffix}")
    assert files[0].stat().st_size > 1000
    if suffix == "pdf":
        # one page a marker (a 150 mm code with its margin: 187.5 mm), A4 in points
        # (210 × 297 mm / 25.4 × 72 = 595.3 × 841.9), each an image of 2480 × 3508 px (300
        # dpi) that fills it
        pdf = files[0].read_bytes()
        assert pdf.startswith(b"%PDF") and len(files) == 1
        assert re.search(rb"/Type /Pages\s*/Count 9\b", pdf)
        boxes = re.findall(rb"/MediaBox \[ 0 0 ([\d.]+) ([\d.]+) \]", pdf)
        assert len(boxes) == 9 and all(abs(float(w) - 595.3) < 0.5 and
                                       abs(float(h) - 841.9) < 0.5 for w, h in boxes)
        assert len(re.findall(rb"/Width 2480\s*/Height 3508", pdf)) == 9
        return
    ids, sides = [], []
    for f in files:
        for s in read_markers(cv2.imread(str(f))):
            ids.append(s.id)
            c = np.asarray(s.corners_px)
            sides.append(float(np.mean(np.hypot(*(c - np.roll(c, -1, axis=0)).T))))
    assert sorted(ids) == list(range(9))
    assert np.asarray(sides) / (DPI / 25.4) == pytest.approx(150.0, abs=0.5)


def test_calib_markers_cli(tmp_path):
    from gridbt.cli.main import main

    assert main(["calib", "markers", str(MISSIONS / "lab_markers.yaml"), "-o",
                 str(tmp_path / "s.pdf")]) == 0
    assert main(["calib", "markers", str(MISSIONS / "grids" / "lab3x3.yaml"), "-o",
                 str(tmp_path / "s.png")]) == 2
    assert main(["calib", "markers", str(LAB_MARKERS), "-o", str(tmp_path / "s.svg")]) == 2
