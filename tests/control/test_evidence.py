"""Arrival evidence (issue #24.1): a stop placed by its crossing is trusted only when the
sightings agree with each other and with dead reckoning; at the goal an untrusted arrival
ends the mission with `arrival unsure` and the figures, never SUCCESS."""

from __future__ import annotations

from types import SimpleNamespace

from gridbt.app.runner import RunOptions, run_mission
from gridbt.control.config import ControlConfig
from gridbt.control.evidence import node_evidence
from gridbt.control.progress import RunProgress
from gridbt.hw.interfaces import Pose
from gridbt.mission.loading import load_mission
from tests.conftest import LAB


def _progress(crossings: list[tuple[float, float]], lengths=(1000.0, 1000.0)) -> RunProgress:
    """A run driven along x; at each (position, distance ahead) a crossing is seen."""
    p = RunProgress(list(lengths), ControlConfig())
    p.start(Pose(0.0, 0.0, 0.0))
    for x, d in crossings:
        p.update(Pose(x, 0.0, 0.0), SimpleNamespace(crossing_distance_mm=d))
    return p


def test_agreeing_sightings_are_sound():
    # node 0 at 1000 and node 1 at 2000, each seen three times a few mm apart
    p = _progress([(500, 499), (650, 352), (780, 222), (1500, 501), (1650, 348), (1780, 221)])
    ev = node_evidence(p, 1, "G")
    assert ev.unsure is None and ev.sightings == 3
    assert abs(ev.placed_mm - 2001) < 3 and abs(ev.disagreement_mm) < 5


def test_a_false_crossing_among_sound_sightings_is_an_outlier():
    # pixel noise made one frame report a crossing 80 mm off; the other three agree
    p = _progress([(1500, 499), (1650, 272), (1700, 301), (1780, 221)])
    ev = node_evidence(p, 1, "G")
    assert ev.unsure is None and ev.agreeing == 3 and ev.sightings == 4


def test_an_unseen_crossing_is_not_evidence_but_the_end_of_a_line_has_none():
    p = _progress([])
    assert node_evidence(p, 1, "G").unsure == "crossing not seen"
    ev = node_evidence(p, 1, "G", crossing=False)      # the grid has no tape across there
    assert ev.unsure is None and ev.sightings == 0


def test_tape_crosses_at_a_tee_not_at_the_end_of_a_line():
    from gridbt.bt.tree import tape_crosses
    from gridbt.world.gridfile import grid_from_data
    g = grid_from_data({"name": "tee", "nodes": {"A": [0, 0], "B": [1000, 0], "C": [2000, 0],
                                                 "N": [1000, 1000]},
                        "edges": [["A", "B", 1], ["B", "C", 1], ["N", "B", 1]]})
    assert tape_crosses(g, "B", "A")          # N–B runs across A–B–C at B
    assert not tape_crosses(g, "C", "B")      # the line ends at C
    assert not tape_crosses(g, "N", "B")


def test_one_far_sighting_is_not_evidence():
    p = _progress([(1500, 560)])
    ev = node_evidence(p, 1, "G")
    assert ev.unsure is not None and "seen 1×" in ev.unsure


def test_sightings_that_drift_with_distance_are_not_evidence():
    # a tilted camera: true distances 500, 350 and 220 mm seen short, the more so the
    # further (380, 290, 200): the node estimates run 1880, 1940, 1980
    p = _progress([(1500, 380), (1650, 290), (1780, 200)])
    ev = node_evidence(p, 1, "G")
    assert ev.unsure is not None and "sightings disagree" in ev.unsure and ev.agreeing == 1
    assert "calibration" in ev.detail()


def test_sightings_that_agree_but_drift_with_distance_are_not_evidence():
    # a camera lower than calibrated: estimates 2120, 2070, 2025, 2004 as it nears, the
    # nearest two agreeing, but ~0.35 mm of node per mm of distance
    p = _progress([(1560, 560), (1630, 440), (1703, 322), (1800, 204)])
    ev = node_evidence(p, 1, "G")
    assert ev.agreeing >= 2 and ev.slope is not None and 0.3 < ev.slope < 0.45
    assert ev.unsure is not None and "drift" in ev.unsure


def test_driving_crabwise_is_a_turned_camera():
    # the body points 5° left of where it goes, all the way (a camera yawed on its mount)
    p = RunProgress([1000.0, 1000.0], ControlConfig())
    p.start(Pose(0.0, 0.0, 5.0))
    for x, d in [(500, 499), (650, 352), (780, 222), (1500, 501), (1650, 348), (1780, 221)]:
        p.update(Pose(float(x), 0.0, 5.0), SimpleNamespace(crossing_distance_mm=d))
    ev = node_evidence(p, 1, "G")
    assert ev.crab_deg is not None and round(ev.crab_deg) == -5
    assert ev.unsure is not None and "crabwise" in ev.unsure


def test_camera_against_dead_reckoning():
    # node 0 placed at 1000; node 1 seen consistently 150 mm further than the grid's 1000
    p = _progress([(500, 500), (700, 300), (1500, 650), (1700, 450), (1850, 300)])
    ev = node_evidence(p, 1, "G")
    assert ev.sightings == 2 and ev.unsure is not None and "dead reckoning" in ev.unsure
    assert round(ev.disagreement_mm) == 150


def test_lab_at_the_defaults_arrives_with_evidence():
    summary, _ = run_mission(load_mission(LAB, ["sim.seed=1"]), RunOptions())
    assert summary.status == "SUCCESS"
    assert summary.to_json()["final_error_mm"] <= 20.0


def test_a_tilted_camera_ends_with_arrival_unsure_not_success():
    # 8° further down than calibrated: a SUCCESS 190 mm off the goal before (by ground truth)
    summary, _ = run_mission(load_mission(LAB, ["sim.seed=1", "sim.camera.pitch_error_deg=8"]),
                             RunOptions())
    j = summary.to_json()
    assert j["final_error_mm"] > 50.0            # the simulator's ground truth
    assert summary.status == "FAILURE" and summary.reason == "arrival unsure"
    assert j["detail"].startswith("at I: ") and "dead reckoning" in j["detail"]
