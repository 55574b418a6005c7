"""What the command line says when something is wrong: one prefix, one line, the file and key,
the choices; with --json one object; every numeric flag bounded."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gridbt.cli.main import build_parser, main
from tests.conftest import mission_path

ROOT = Path(__file__).resolve().parents[2]
LAB = mission_path("lab_a_to_i")


def gridbt(*argv: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "gridbt", *argv], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)


def test_bad_mission_with_json_prints_one_error_object(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\ngrid: grids/none.yaml\nstart: {node: A, heading: N}\n"
                   "goal: {node: I}\n")
    p = gridbt("run", str(bad), "--json")
    assert p.returncode == 2
    obj = json.loads(p.stdout)                       # exactly one object, nothing else
    assert list(obj) == ["error"] and "grid" in obj["error"] and str(bad) in obj["error"]
    assert p.stderr.count("\n") == 1 and p.stderr.startswith("gridbt: error: ")


@pytest.mark.parametrize("argv", [
    ["plan"], ["plan", LAB, "--bogus"], ["run"], ["calib", "fit"], ["frobnicate"],
    ["plan", LAB, "--planner", ""], ["hw", "emulate", LAB, "--duration", "-1"],
])
def test_usage_errors_have_one_prefix_and_name_the_command(capsys, argv):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("gridbt: error: ")
    assert err.count("gridbt:") == 1 and "--help" in err


def test_usage_error_with_json_is_an_object(capsys):
    assert main(["plan", LAB, "--json", "--planner", "quickest"]) == 2
    out = capsys.readouterr().out
    assert "invalid choice: 'quickest'" in json.loads(out)["error"]


def test_planner_choices_are_listed(capsys):
    with pytest.raises(SystemExit):
        main(["plan", "--help"])
    assert "{greedy,dijkstra,bfs,dfs,astar,fastest}" in capsys.readouterr().out


def _actions(parser: argparse.ArgumentParser, prefix: str = "gridbt"):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _actions(sub, f"{prefix} {name}")
        else:
            yield prefix, action


def test_every_numeric_flag_is_bounded():
    numeric = 0
    for where, action in _actions(build_parser()):
        assert action.type not in (int, float), f"{where} {action.dest}: unbounded {action.type}"
        if getattr(action.type, "__name__", "") == "number":
            numeric += 1
            for text in ("nan", "inf", "-1e12", "1e12"):
                with pytest.raises(argparse.ArgumentTypeError):
                    action.type(text)
    assert numeric >= 12


@pytest.mark.parametrize("argv,needle", [
    (["calib", "project", "calib/axis207w_160x120.yaml", "nan", "0"], "argument x"),
    (["calib", "fit", "x.png", "--board", "6x4", "--square", "-3", "--origin-unknown",
      "-o", "c.yaml"], "argument --square: expected more than 0"),
    (["calib", "fit", "x.png", "--board", "6x4", "--square", "30", "--origin-mm", "1", "2",
      "--rotation-deg", "400", "-o", "c.yaml"], "argument --rotation-deg"),
    (["hw", "emulate", LAB, "--latency-ms", "-5"], "argument --latency-ms"),
    (["hw", "check", LAB, "--frames", "0"], "argument --frames"),
])
def test_out_of_range_numbers_exit_2(capsys, argv, needle):
    assert main(argv) == 2
    assert needle in capsys.readouterr().err


def test_calib_fit_without_origin_names_the_flag(capsys, tmp_path):
    base = ["calib", "fit", str(tmp_path / "a.png"), "--board", "6x4", "--square", "30",
            "-o", str(tmp_path / "c.yaml")]
    assert main(base) == 2
    err = capsys.readouterr().err
    assert "--origin-mm X Y is required" in err and "--origin-unknown" in err
    assert main(base + ["--origin-mm", "300", "0"]) == 2
    assert "--rotation-deg A is required" in capsys.readouterr().err
    assert main(base + ["--origin-unknown", "--rotation-deg", "0"]) == 2
    assert "cannot be combined" in capsys.readouterr().err
    assert not (tmp_path / "c.yaml").exists()


def test_diagonal_edge_names_the_grid_file(tmp_path, capsys):
    (tmp_path / "g.yaml").write_text("name: g\nnodes: {A: [0, 0], B: [1000, 1000]}\n"
                                     "edges: [[A, B, 1]]\n")
    m = tmp_path / "m.yaml"
    m.write_text("name: m\ngrid: g.yaml\nstart: {node: A, heading: N}\ngoal: {node: B}\n")
    for argv in (["run", str(m), "--no-display"], ["dot", str(m)]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "g.yaml: edges: edge A→B runs at 45°" in err, argv
        assert "docs/grids.md" in err
    # planning is fine: the route, and why it cannot be driven
    assert main(["plan", str(m)]) == 0
    out = capsys.readouterr().out
    assert "route A B  cost 1" in out
    assert "cannot be driven: " in out and "g.yaml: edges: edge A→B runs at 45°" in out
    inline = tmp_path / "inline.yaml"
    inline.write_text("name: m\ngrid: {name: g, nodes: {A: [0, 0], B: [1000, 1000]}, "
                      "edges: [[A, B, 1]]}\nstart: {node: A, heading: N}\ngoal: {node: B}\n")
    assert main(["run", str(inline), "--no-display"]) == 2
    assert f"{inline}: grid.edges: edge A→B" in capsys.readouterr().err
    assert main(["plan", str(inline), "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["route"] == ["A", "B"] and obj["motions"] is None
    assert f"{inline}: grid.edges: edge A→B" in obj["undrivable"]


def test_off_compass_heading_names_the_mission(tmp_path, capsys):
    m = tmp_path / "m.yaml"
    m.write_text(f"name: m\ngrid: {ROOT / 'missions/grids/lab3x3.yaml'}\n"
                 "start: {node: A, heading: 45}\ngoal: {node: I}\nplanner: fastest\n")
    assert main(["plan", str(m)]) == 2
    assert f"{m}: start heading 45°" in capsys.readouterr().err


def test_run_checks_output_paths_before_anything_moves(tmp_path, capsys):
    for flag, path, needle in (("--plot", "/nonexistent-dir/p.png", "does not exist"),
                               ("--plot", str(tmp_path / "p.txt"), "cannot write .txt"),
                               ("--dot", str(tmp_path / "t.doc"), "cannot write .doc"),
                               ("--trace", "/nonexistent-dir/t.jsonl", "does not exist")):
        assert main(["run", LAB, "--json", flag, path]) == 2
        out, err = capsys.readouterr()
        assert needle in json.loads(out)["error"] and needle in err
    assert list(tmp_path.iterdir()) == []


def test_port_error_says_why_once(tmp_path):
    from gridbt.errors import BaseError
    from gridbt.hw.drivers.ea09_serial import EA09Base

    with pytest.raises(BaseError) as info:
        EA09Base(str(tmp_path / "no-such-pty"))
    text = str(info.value)
    assert text.endswith(": No such file or directory") and "Errno" not in text


def test_mission_refuses_an_uncalibrated_file(tmp_path, capsys):
    from gridbt.perception.camera import CameraModel, load_default

    data = load_default().to_data()
    data["uncalibrated"] = "board position on the floor not measured"
    cal = tmp_path / "cam.yaml"
    CameraModel.from_data(data).save(cal)
    m = tmp_path / "m.yaml"
    m.write_text(f"name: m\ngrid: {ROOT / 'missions/grids/lab3x3.yaml'}\n"
                 "start: {node: A, heading: N}\ngoal: {node: I}\ncalibration: cam.yaml\n")
    assert main(["run", str(m), "--no-display"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "calibration: cam.yaml is marked uncalibrated" in err
    assert str(m) in err
