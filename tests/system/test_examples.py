"""The guide's code (examples/, docs/extending.md) works from a folder outside the repository
with only the installed package: its unit tests pass on gridbt.testing's fixtures, and its
mission runs, shows its plugins in `dot` and in the trace, and stops on its guard."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from gridbt.cli.main import main
from tests.conftest import ROOT

EXAMPLES = ROOT / "examples"
GUIDE = ROOT / "docs" / "extending.md"


@pytest.fixture
def outside(tmp_path: Path) -> Path:
    """A copy of examples/ in a temporary folder (which is the working directory)."""
    dest = tmp_path / "lab" / "examples"
    shutil.copytree(EXAMPLES, dest, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dest


def clean_env() -> dict[str, str]:
    """The environment without anything that would put the repository on the path."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTEST_ADDOPTS")}
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


@pytest.mark.slow  # a pytest in a new process: ~2.5 s
def test_the_examples_pass_their_own_tests_outside_the_repo(outside):
    p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        "test_mylab.py"], cwd=outside, capture_output=True, text=True,
                       env=clean_env(), timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "3 passed" in p.stdout
    assert str(ROOT / "tests") not in p.stdout


def test_the_example_mission_runs_shows_its_plugins_and_stops_on_its_guard(
        outside, monkeypatch, capsys):
    monkeypatch.chdir(outside.parent)   # not where mylab/ is: found next to the mission
    mission = str(outside / "mylab.yaml")
    assert main(["dot", mission]) == 0
    dot = capsys.readouterr().out
    for label in ('label="Battery below 23 V? guard', "MarkVisit", '"Wait 2 s"', '"At H',
                  '"Safe stop (battery below 23 V)"'):
        assert label in dot, label
    assert main(["run", mission, "--json", "--trace", "run.jsonl"]) == 0
    assert json.loads(capsys.readouterr().out)["status"] == "SUCCESS"
    records = [json.loads(line) for line in Path("run.jsonl").read_text().splitlines()]
    events = [e for r in records for e in r.get("events", [])]
    step = next(e for e in events if e["event"] == "node actions")
    assert step["node"] == "H" and step["actions"] == ["MarkVisit", "Wait 2 s"]
    assert any(e["event"] == "visit marked" for e in events)
    assert sum(r["active"] == "Wait 2 s" for r in records) == 40       # 2 s at 20 Hz
    assert json.loads(Path("visits.jsonl").read_text())["node"] == "H"
    # the guard's threshold trips: its reason, zero velocity, exit 1
    code = main(["run", mission, "--set", "sim.battery.full_v=22.8", "--trace", "trip.jsonl"])
    err = capsys.readouterr().err
    assert code == 1 and "battery below 23 V" in err
    last = json.loads(Path("trip.jsonl").read_text().splitlines()[-1])
    assert last["reason"] == "battery below 23 V" and last["setpoint"] == [0.0, 0.0, 0.0]
    assert {"event": "guard", "reason": "battery below 23 V"}.items() <= last["events"][0].items()


@pytest.mark.slow
def test_the_example_mission_from_the_command_line_outside_the_repo(outside):
    env = clean_env()

    def gridbt(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "gridbt", *args], cwd=outside.parent,
                              capture_output=True, text=True, env=env, timeout=120)

    p = gridbt("run", "examples/mylab.yaml", "--json", "--trace", "run.jsonl")
    assert p.returncode == 0 and json.loads(p.stdout)["status"] == "SUCCESS", p.stderr
    trace = (outside.parent / "run.jsonl").read_text()
    assert '"MarkVisit"' in trace and '"Wait 2 s"' in trace
    p = gridbt("dot", "examples/mylab.yaml")
    assert p.returncode == 0 and "MarkVisit" in p.stdout and "Battery below 23 V?" in p.stdout
    p = gridbt("run", "examples/mylab.yaml", "--set", "sim.battery.full_v=22.8")
    assert p.returncode == 1 and "battery below 23 V" in p.stderr
    # one line says why (the other, at the start, that the keys are off without a terminal)
    lines = [ln for ln in p.stderr.splitlines() if not ln.startswith("gridbt: keys")]
    assert len(lines) == 1 and lines[0].startswith("gridbt: mission failed: battery below")


def test_the_guide_shows_the_example_code_as_it_is():
    """Every code block of the guide that names an example file is that file's text."""
    text = GUIDE.read_text(encoding="utf-8")
    blocks = text.split("```")[1::2]
    named = {}
    for block in blocks:
        first, _, body = block.partition("\n")
        if first.startswith(("python", "yaml")) and "examples/" in body.splitlines()[0]:
            path = body.splitlines()[0].split("examples/", 1)[1].strip()
            named[path] = body.split("\n", 1)[1]
    assert set(named) >= {"mylab/conditions.py", "mylab/guards.py", "mylab/actions.py",
                          "mylab.yaml", "test_mylab.py"}
    for path, body in named.items():
        assert (EXAMPLES / path).read_text(encoding="utf-8") == body, path


def test_the_examples_and_the_guide_import_only_the_public_face():
    """A plugin needs nothing but `gridbt.bt` (and `gridbt.testing` for its tests): no
    deeper gridbt module and no py_trees import in the examples or in the guide's code."""
    import ast

    sources = {str(p.relative_to(EXAMPLES)): p.read_text(encoding="utf-8")
               for p in EXAMPLES.rglob("*.py")}
    blocks = GUIDE.read_text(encoding="utf-8").split("```")[1::2]
    sources.update({f"guide block {i}": b.partition("\n")[2] for i, b in enumerate(blocks)
                    if b.startswith("python")})
    wrong = []
    for name, text in sources.items():
        for node in ast.walk(ast.parse(text)):
            mods = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            wrong += [f"{name}: {m}" for m in mods
                      if m.split(".")[0] in ("gridbt", "py_trees")
                      and m not in ("gridbt.bt", "gridbt.testing")]
    assert wrong == []
