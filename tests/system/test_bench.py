"""The benchmarks still run against the code they measure.

A benchmark is not a test of speed (timings vary with the machine and are judged by
whoever reads the figures), but one that breaks when the code under it changes says
nothing at all: each runs here at its smallest settings and must print its table, every
row measured, without a traceback. Exit codes that report a missed speed target are
allowed; a crash is not.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.conftest import ROOT

pytestmark = pytest.mark.slow


def _bench(*args: str) -> str:
    p = subprocess.run([sys.executable, str(ROOT / "bench" / args[0]), *args[1:]],
                       capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert "Traceback" not in p.stderr, p.stderr[-3000:]
    assert p.returncode in (0, 1), (p.returncode, p.stderr[-2000:])
    return p.stdout


def test_executive_bench_prints_tick_and_recording_shares() -> None:
    out = _bench("executive.py")
    for row in ("tick without vision", "tick + vision + control", "bare py_trees tree",
                "detect_line alone", "MCAP recorder"):
        assert row in out, (row, out)
    assert "% of a tick" in out


def test_planner_bench_prints_every_planner_beside_its_peers() -> None:
    out = _bench("planners.py", "--quick", "--sizes", "100")
    for row in ("dijkstra (first call", "astar (warm", "fastest (warm",
                "re-plan after a block (worst)"):
        assert row in out, (row, out)
    assert "target 100×100 astar" in out


def test_vision_bench_prints_both_sizes() -> None:
    out = _bench("vision.py", "--frames", "20")
    assert "160" in out and "640" in out, out


def test_tracking_bench_scores_a_lab_run_beside_the_baseline() -> None:
    out = _bench("tracking.py", "--mission", "lab", "--seeds", "1")
    row = next(line for line in out.splitlines() if line.startswith("lab "))
    assert row.split()[1] == "1/1", row       # the lab run succeeded
    assert "|" in row and "10/10" in row.split("|")[1], row   # the baseline's figures beside it


def test_physics_bench_runs_the_lab_on_both_body_models() -> None:
    pytest.importorskip("mujoco")
    out = _bench("physics.py", "--mission", "lab", "--seeds", "1")
    rows = [line.split() for line in out.splitlines() if line.startswith("lab ")]
    assert [r[1] for r in rows] == ["gridbt", "mujoco"], out
    assert all(r[2] == "1/1" for r in rows), out     # both runs succeeded
