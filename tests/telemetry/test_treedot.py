"""`gridbt dot` and `gridbt run --dot`: kinds in words (no glyph the default fonts lack),
statuses as colours after a run."""

from __future__ import annotations

import shutil

import py_trees
import pytest

from gridbt.app.runner import RunOptions, run_mission
from gridbt.cli.main import main
from gridbt.mission.loading import load_mission
from gridbt.telemetry.dot import STATUS_FILL, tree_dot
from tests.conftest import mission_path

LAB = mission_path("lab_a_to_i")


def nodes(graph):
    return {n.get_label().strip('"').split("\\n")[0]: n for n in graph.get_nodes()
            if n.get_name() not in ("node", "graph", "edge")}


def test_before_a_run_kinds_are_words(capsys):
    assert main(["dot", LAB]) == 0
    text = capsys.readouterr().out
    assert "Ⓜ" not in text and all(ord(c) < 0x2190 or c == "→" for c in text)
    assert '"Mission\\nSequence, memory"' in text
    assert '"Guarded execution\\nSelector, no memory"' in text
    assert "SUCCESS" not in text


def test_after_a_run_nodes_are_coloured_by_status(tmp_path):
    py_trees.blackboard.Blackboard.clear()
    mission = load_mission(mission_path("lab_obstacle_dg"))
    summary, ex = run_mission(mission, RunOptions())
    assert summary.status == "SUCCESS"
    got = nodes(tree_dot(ex.tree.root, statuses=True))
    by_name = {b.name: b for b in ex.tree.root.iterate()}
    assert set(got) == set(by_name)
    for name, node in got.items():
        assert node.get("fillcolor") == STATUS_FILL[by_name[name].status], name
        assert by_name[name].status.name in node.get_label()
    assert got["Mission"].get("fillcolor") == "palegreen"
    assert got["Collision?"].get("fillcolor") == "lightsalmon"
    assert got["Follow line F→I"].get("fillcolor") == "palegreen"   # the re-planned route


def test_run_dot_writes_the_final_tree(tmp_path):
    out = tmp_path / "final.dot"
    assert main(["run", mission_path("lab_obstacle_dg"), "--no-display", "--dot", str(out)]) == 0
    text = out.read_text()
    assert "Follow line D→E" in text and "Follow line A→D" not in text
    assert "fillcolor=palegreen" in text


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz is not installed")
def test_png_renders_with_graphviz(tmp_path):
    out = tmp_path / "final.png"
    assert main(["run", LAB, "--no-display", "--dot", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
