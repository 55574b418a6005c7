"""`gridbt run` and `gridbt dot` through the real command line (subprocess)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from gridbt.cli.main import main
from tests.conftest import mission_path

LAB = mission_path("lab_a_to_i")
KEYS = {"status", "reason", "route", "motions", "time_s", "distance_mm", "cross_track_rms_mm",
        "cross_track_max_mm", "replans", "ticks", "final_node", "final_heading_deg"}


def gridbt(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "gridbt", *args], capture_output=True,
                          text=True, timeout=timeout)


def test_run_json_is_one_object_and_meets_the_goals(tmp_path):
    plot = tmp_path / "run.png"
    trace = tmp_path / "trace.jsonl"
    p = gridbt("run", LAB, "--json", "--plot", str(plot), "--trace", str(trace))
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)  # exactly one JSON document, nothing else on stdout
    assert KEYS <= set(out)
    assert out["status"] == "SUCCESS" and out["reason"] is None
    assert out["final_node"] == "I" and out["route"] == ["A", "D", "G", "H", "I"]
    assert out["cross_track_rms_mm"] <= 10 and out["time_s"] <= 30
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    lines = trace.read_text().splitlines()
    assert len(lines) == out["ticks"]
    assert all(json.loads(line)["t"] >= 0 for line in lines)
    # ground truth once the robot is at rest: in the summary and the trace's last record
    last = json.loads(lines[-1])
    assert 0 <= out["final_error_mm"] < 50 and abs(out["final_heading_error_deg"]) < 5
    assert last["final_error_mm"] == out["final_error_mm"]
    assert last["final_heading_error_deg"] == out["final_heading_error_deg"]
    assert last["rest"]["t"] >= last["t"]


def test_run_failure_exits_1_with_the_reason(tmp_path):
    p = gridbt("run", LAB, "--set", "sim.battery.drop_at_s=1", "--set", "sim.battery.drop_to_v=20")
    assert p.returncode == 1
    assert "battery low" in p.stderr and "Traceback" not in p.stderr


@pytest.mark.parametrize("args,needle", [
    (["run", mission_path("nope")], "file not found"),
    (["run", LAB, "--set", "control.speed_mm_s=-5"], "control.speed_mm_s"),
    (["run", LAB, "--set", "sim.camera.latency_ms=lots"], "sim.camera.latency_ms"),
    (["run", LAB, "--set", "nonsense"], "KEY=VALUE"),
    (["run", LAB, "--trace", "/nonexistent-dir/t.jsonl"], "--trace"),
    (["dot", LAB, "-o", "/tmp/tree.doc"], "cannot write .doc files"),
    (["run", LAB, "--plot", "/nonexistent-dir/p.png"], "folder /nonexistent-dir does not exist"),
    (["run", LAB, "--plot", "/tmp/p.txt"], "--plot /tmp/p.txt: cannot write .txt"),
    (["run", LAB, "--dot", "/nonexistent-dir/t.dot"], "--dot"),
    (["run", LAB, "--set", "grid={nodes: {A: [0, 0], I: [1000, 1000]}, edges: [[A, I, 1]]}"],
     "diagonal"),
])
def test_bad_input_exits_2_with_one_line(args, needle, capsys):
    # in process (the exit-code path of a real process is covered by the tests around it)
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2, err
    assert needle in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_dot_names_every_skill_of_the_route_in_order(tmp_path):
    p = gridbt("dot", LAB)
    assert p.returncode == 0, p.stderr
    skills = ["Follow line A→D", "Follow line D→G", "Turn right at G", "Follow line G→H",
              "Follow line H→I"]
    positions = [p.stdout.index(f'"{s}"') for s in skills]
    assert positions == sorted(positions)
    for name in ("Collision?", "Battery low?", "Quit requested?", "Paused?", "At goal I?"):
        assert f'"{name}"' in p.stdout
    out = tmp_path / "tree.dot"
    assert gridbt("dot", LAB, "-o", str(out)).returncode == 0
    assert out.read_text() == p.stdout


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz is not installed")
def test_dot_renders_svg_with_graphviz(tmp_path):
    out = tmp_path / "tree.svg"
    p = gridbt("dot", LAB, "-o", str(out))
    assert p.returncode == 0, p.stderr
    assert "<svg" in out.read_text() and "Turn right at G" in out.read_text()


def test_dot_without_graphviz_says_so(tmp_path, monkeypatch, capsys):
    from gridbt.cli import main as cli

    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert cli.main(["dot", LAB, "-o", str(tmp_path / "t.svg")]) == 2
    err = capsys.readouterr().err
    assert "needs Graphviz" in err and "FILE.dot works without it" in err
    assert not (tmp_path / "t.svg").exists()


def test_ctrl_c_quits_with_a_safe_stop(tmp_path):
    import signal
    import time

    trace = tmp_path / "trace.jsonl"
    p = subprocess.Popen([sys.executable, "-m", "gridbt", "run", LAB, "--realtime", "--json",
                          "--trace", str(trace)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and (not trace.exists() or trace.stat().st_size < 2000):
        time.sleep(0.1)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 1, err
    summary = json.loads(out)
    assert summary["status"] == "FAILURE" and summary["reason"] == "quit"
    last = json.loads(trace.read_text().splitlines()[-1])
    assert last["setpoint"] == [0.0, 0.0, 0.0] and last["reason"] == "quit"
    assert "Traceback" not in err
