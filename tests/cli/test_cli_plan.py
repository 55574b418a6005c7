"""`gridbt plan`: readable and JSON output, and a table of malformed missions and grids."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gridbt.cli.main import main
from tests.conftest import mission_path

ROOT = Path(__file__).resolve().parents[2]
LAB = ROOT / "missions" / "lab_a_to_i.yaml"

GOOD_GRID = """name: g
layout: {rows: 2, cols: 2, spacing_mm: 1000}
"""
MISSION = """name: t
grid: grid.yaml
start: {node: A, heading: N}
goal: {node: D}
planner: dijkstra
"""
MATRIX_2X2 = """name: g
layout: {rows: 2, cols: 2}
weights:
  - [0, 1, 1, 0]
  - [1, 0, 0, 1]
  - [1, 0, 0, 1]
  - [0, 1, 1, 0]
"""


def run(capsys, *argv):
    code = main(["plan", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def write(tmp_path, mission=MISSION, grid=GOOD_GRID):
    (tmp_path / "grid.yaml").write_text(grid, encoding="utf-8")
    path = tmp_path / "m.yaml"
    path.write_text(mission, encoding="utf-8")
    return path


def test_lab_readable(capsys):
    code, out, err = run(capsys, LAB)
    assert code == 0 and err == ""
    assert "route A D G H I" in out and "cost 7" in out and "motions: S S R S S" in out


def test_lab_json_has_exactly_the_issue_keys(capsys):
    code, out, err = run(capsys, LAB, "--json", "--set", "goal.heading=S")
    assert code == 0 and err == ""
    assert len(out.strip().splitlines()) == 1
    obj = json.loads(out)
    assert set(obj) == {"planner", "route", "cost", "motions", "ties", "expanded"}
    assert obj == {"planner": "dijkstra", "route": list("ADGHI"), "cost": 7.0,
                   "motions": list("SSRSSR"), "ties": [], "expanded": obj["expanded"]}
    assert isinstance(obj["expanded"], int) and obj["expanded"] > 0


def test_greedy_via_option(capsys):
    code, out, _ = run(capsys, LAB, "--planner", "greedy", "--json")
    obj = json.loads(out)
    assert code == 0 and obj["route"] == list("ABEFI") and obj["cost"] == 10


def test_ties_printed(capsys, tmp_path):
    code, out, _ = run(capsys, write(tmp_path))
    assert code == 0 and out.count("tie:") == 1
    code, out, _ = run(capsys, write(tmp_path), "--json")
    obj = json.loads(out)
    assert sorted([obj["route"]] + obj["ties"]) == [["A", "B", "D"], ["A", "C", "D"]]


def test_already_there(capsys, tmp_path):
    path = write(tmp_path, MISSION.replace("{node: D}", "{node: A, heading: E}"))
    code, out, _ = run(capsys, path, "--json")
    obj = json.loads(out)
    assert code == 0 and obj["route"] == [] and obj["motions"] == ["R"] and obj["cost"] == 0


def test_unreachable_json_is_one_object_and_exit_1(capsys, tmp_path):
    grid = 'name: g\nnodes: {A: [0, 0], B: [1000, 0], D: [0, 1000]}\nedges: [[A, B, 1]]\n'
    code, out, err = run(capsys, write(tmp_path, grid=grid), "--json")
    assert code == 1 and err == ""
    obj = json.loads(out)
    assert obj["route"] == [] and obj["cost"] is None and "cannot be reached" in obj["error"]


# (description, mission text or None for the default, grid text or None, extra argv,
#  expected exit code, text the single stderr line must contain)
CASES = [
    ("yaml syntax error", "name: t\nstart: {node: A\n", None, [], 2, "YAML syntax error"),
    ("missing goal", MISSION.replace("goal: {node: D}\n", ""), None, [], 2, "goal: missing"),
    ("unknown key", MISSION + "planer: bfs\n", None, [], 2, "planer: unknown key"),
    ("unknown node", MISSION.replace("{node: D}", "{node: J}"), None, [], 2,
     "goal.node: 'J' is not a node of grid g"),
    ("bad heading", MISSION.replace("heading: N", "heading: NE"), None, [], 2,
     "start.heading: 'NE' is not a heading"),
    ("missing start heading", MISSION.replace(", heading: N", ""), None, [], 2,
     "start.heading: missing"),
    ("zero weight", None,
     "name: g\nnodes: {A: [0, 0], D: [0, 1000]}\nedges: [[A, D, 0]]\n", [], 2,
     "edges[0].weight: weight must be positive"),
    ("negative matrix weight", None, MATRIX_2X2.replace("[0, 1, 1, 0]", "[0, -1, 1, 0]", 1),
     [], 2, "weights[0][1]: weight must be positive"),
    ("non-square matrix", None, MATRIX_2X2.replace("[1, 0, 0, 1]", "[1, 0, 0]", 1), [], 2,
     "weights[1]: row has 3 entries"),
    ("matrix size != node count", None,
     "name: g\nlayout: {rows: 2, cols: 2}\nweights: [[0, 1], [1, 0]]\n", [], 2,
     "weights: matrix has 2 rows, the grid has 4 nodes"),
    ("edge to unknown node", None,
     "name: g\nnodes: {A: [0, 0], D: [0, 1000]}\nedges: [[A, X, 1]]\n", [], 2,
     "edges[0]: to 'X' is not a node"),
    ("unknown planner", MISSION.replace("dijkstra", "quickest"), None, [], 2,
     "planner: 'quickest' is not a planner"),
    ("unknown planner option", None, None, ["--planner", "quickest"], 2,
     "argument --planner: invalid choice: 'quickest' (choose from 'greedy', 'dijkstra'"),
    ("empty planner option", None, None, ["--planner", ""], 2,
     "argument --planner: invalid choice: ''"),
    ("unreachable goal", None,
     "name: g\nnodes: {A: [0, 0], B: [1000, 0], D: [0, 1000]}\nedges: [[A, B, 1]]\n", [], 1,
     "no route: D cannot be reached from A"),
    ("top level not a mapping", "- just\n- a list\n", None, [], 2,
     "a mission must be a mapping"),
    ("grid file missing", MISSION.replace("grid.yaml", "nope.yaml"), None, [], 2,
     "grid: nope.yaml: file not found"),
    ("grid not a mapping", None, "[1, 2, 3]\n", [], 2, "a grid must be a mapping"),
    ("layout rows zero", None, "name: g\nlayout: {rows: 0, cols: 2}\n", [], 2, "layout.rows"),
    ("duplicate edge", None,
     "name: g\nnodes: {A: [0, 0], D: [0, 1000]}\nedges: [[A, D, 1], [A, D, 2]]\n", [], 2,
     "edges[1]: duplicate edge A→D"),
    ("negative speed", MISSION + "control: {speed_mm_s: -5}\n", None, [], 2,
     "control.speed_mm_s: must be greater than 0"),
    ("bad --set", None, None, ["--set", "planner"], 2, "--set: expected KEY=VALUE"),
    ("unknown robot", MISSION + "robot: roomba\n", None, [], 2, "robot: 'roomba'"),
    ("mission file missing", None, None, ["--", "absent.yaml"], 2, "file not found"),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_malformed_inputs_exit_with_one_line(capsys, tmp_path, case):
    _, mission, grid, extra, want_code, want_text = case
    path = write(tmp_path, mission or MISSION, grid or GOOD_GRID)
    argv = [str(tmp_path / extra[1])] if extra[:1] == ["--"] else [path, *extra]
    code, out, err = run(capsys, *argv)
    assert code == want_code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert want_text in lines[0], lines[0]
    assert "Traceback" not in err and out == ""


def test_table_is_big_enough():
    assert len(CASES) >= 15


def _cli(*argv, cwd=ROOT):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "gridbt", "plan", *map(str, argv)], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=60)


def test_python_m_gridbt_plan_lab():
    p = _cli(mission_path("lab_a_to_i"))
    assert p.returncode == 0, p.stderr
    assert "A D G H I" in p.stdout and p.stderr == ""


def test_subprocess_bad_input_has_no_traceback(tmp_path):
    path = write(tmp_path, MISSION.replace("heading: N", "heading: NE"))
    p = _cli(path)
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr.count("\n") == 1 and "start.heading" in p.stderr
    assert "Traceback" not in p.stderr


def test_many_ties_are_capped_and_said(capsys, tmp_path):
    grid = "name: big\nlayout: {rows: 6, cols: 6}\n"
    path = write(tmp_path, MISSION.replace("{node: A,", "{node: r0c0,")
                 .replace("{node: D}", "{node: r5c5}"), grid)
    code, out, _ = run(capsys, path)
    assert code == 0 and out.count("tie:") == 100
    assert "more ties exist; only the first 100 are listed" in out
