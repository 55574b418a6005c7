"""A 50x50 floor with a marker every 10 nodes and odometry that drifts 20 % (slow: about
100 m driven, one to two minutes): the node count is lost without the markers and kept
with them, the re-localisations in the trace."""

from __future__ import annotations

import json

import pytest

from gridbt.app.runner import RunOptions, run_mission
from gridbt.mission.loading import load_mission

pytestmark = pytest.mark.slow


def floor50(tmp_path, markers: bool) -> str:
    """North along column 0, then east along row 49; markers beside every tenth node of
    the route, ahead and to the right of a robot driving it."""
    nodes: dict[str, dict] = {f"r{r}c0": {"id": r // 10} for r in range(10, 50, 10)}
    nodes.update({f"r49c{c}": {"id": 10 + c // 10, "offset_mm": [500, -105],
                               "angle_deg": -90} for c in range(10, 50, 10)})
    grid: dict = {"name": "floor50", "layout": {"rows": 50, "cols": 50, "spacing_mm": 1000}}
    if markers:
        grid["markers"] = {"nodes": nodes}
    mission = {"name": "50x50", "grid": grid, "start": {"node": "r0c0", "heading": "N"},
               "stops": [{"node": "r49c0"}], "goal": {"node": "r49c49"}, "robot": "sim"}
    path = tmp_path / f"floor50_{markers}.yaml"
    path.write_text(json.dumps(mission))
    return str(path)


# odometry reads 20 % long; the default lab's window light (4 %/m) would be 3x at 50 m
DRIFT = ["sim.body.odo_scale_error=0.2", "sim.floor.light_gradient_per_m=[0, 0]"]


def test_markers_keep_the_count_on_a_50x50_floor(tmp_path):
    trace = tmp_path / "run.jsonl"
    mission = load_mission(floor50(tmp_path, True), DRIFT)
    summary, ex = run_mission(mission, RunOptions(trace=str(trace)))
    events = [json.loads(line) for line in trace.read_text().splitlines()]
    fixes = [e for rec in events for e in rec.get("events", [])
             if e.get("event") == "marker relocalised"]
    assert summary.status == "SUCCESS", summary.reason
    assert ex.final_truth["final_error_mm"] <= 50.0
    assert fixes, "no re-localisation in the trace"
    assert all(f["node"] != f["counted"] for f in fixes)


def test_without_markers_the_count_is_lost(tmp_path):
    summary, _ = run_mission(load_mission(floor50(tmp_path, False), DRIFT), RunOptions())
    assert summary.status != "SUCCESS"
