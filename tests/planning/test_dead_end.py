"""greedy walking into a dead end is named as such (`dead end at NODE`), not `no route`:
there may well be a route, greedy just does not look back (issue #24.8)."""

from __future__ import annotations

from pathlib import Path

from gridbt.app.runner import RunOptions, run_mission
from gridbt.cli.main import main
from gridbt.mission.loading import load_mission

GRID = """name: t
nodes: {A: [0, 0], B: [1000, 0], C: [0, 1000]}
edges: [[A, B, 1], [A, C, 2], [C, A, 1]]
"""
MISSION = """name: dead end
grid: g.yaml
start: {node: A, heading: E}
goal: {node: C}
planner: PLANNER
robot: sim
"""


def _mission(tmp_path: Path, planner: str) -> Path:
    (tmp_path / "g.yaml").write_text(GRID)
    path = tmp_path / "m.yaml"
    path.write_text(MISSION.replace("PLANNER", planner))
    return path


def test_a_run_ends_with_the_dead_end_and_its_node(tmp_path):
    summary, _ = run_mission(load_mission(_mission(tmp_path, "greedy")), RunOptions())
    assert summary.status == "FAILURE"
    assert summary.reason == "dead end at B"
    assert "route so far A B" in summary.to_json()["detail"]


def test_dijkstra_finds_the_route_greedy_missed(tmp_path):
    summary, _ = run_mission(load_mission(_mission(tmp_path, "dijkstra")), RunOptions())
    assert summary.status == "SUCCESS" and summary.route == ["A", "C"], summary.reason


def test_plan_names_the_dead_end(tmp_path, capsys):
    assert main(["plan", str(_mission(tmp_path, "greedy"))]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and ": dead end at B: " in err[0] and "no route" not in err[0]
