"""The trace rebuilds the tree: structure first, status changes per tick, re-plans."""

from __future__ import annotations

import json

import py_trees
from py_trees.common import Status

from gridbt.app.runner import RunOptions, run_mission
from gridbt.mission.loading import load_mission
from gridbt.telemetry.trace import TreeState, TreeTrace, walk
from tests.conftest import mission_path


def live_view(root) -> list[tuple[str, int, str]]:
    """(name, depth, status) of every node, parents first, read from the live tree."""
    depth = {root.id: 0}
    out = []
    for node, parent, _ in walk(root):
        if parent is not None:
            depth[node.id] = depth[parent.id] + 1
        out.append((node.name, depth[node.id], node.status.name))
    return out


def test_walk_is_parents_first_in_child_order():
    a, b, c = (py_trees.behaviours.Success(n) for n in "abc")
    inner = py_trees.composites.Sequence("inner", memory=False, children=[b, c])
    root = py_trees.composites.Selector("root", memory=False, children=[a, inner])
    assert [(n.name, i) for n, _, i in walk(root)] == [
        ("root", 0), ("a", 0), ("inner", 1), ("b", 0), ("c", 1)]


def test_replaced_subtree_is_recorded_added_and_removed():
    old = py_trees.composites.Sequence("Route", memory=True,
                                       children=[py_trees.behaviours.Running("go")])
    guard = py_trees.behaviours.Failure("guard")
    root = py_trees.composites.Selector("root", memory=False, children=[guard, old])
    tt, state = TreeTrace(), TreeState()
    root.tick_once()
    first = tt.keys(root)
    assert [n["name"] for n in first["tree"]] == ["root", "guard", "Route", "go"]
    assert first["changes"] == {"0": "RUNNING", "1": "FAILURE", "2": "RUNNING", "3": "RUNNING"}
    state.apply(first)
    root.tick_once()
    assert tt.keys(root) == {}  # nothing changed: nothing said
    new = py_trees.composites.Sequence("Route", memory=True,
                                       children=[py_trees.behaviours.Success("a"),
                                                 py_trees.behaviours.Running("b")])
    root.replace_child(old, new)
    root.tick_once()
    rec = tt.keys(root)
    assert rec["tree_removed"] == [2, 3]
    assert [(n["id"], n["name"], n["parent"], n["index"]) for n in rec["tree_added"]] == [
        (4, "Route", 0, 1), (5, "a", 4, 0), (6, "b", 4, 1)]
    assert state.apply(rec) is True
    assert [(n.name, d, state.status[n.id]) for n, d in state.order()] == live_view(root)


def test_trace_rebuilds_the_live_tree_at_every_tick_through_a_replan(tmp_path):
    py_trees.blackboard.Blackboard.clear()
    mission = load_mission(mission_path("lab_obstacle_dg"))
    trace = tmp_path / "trace.jsonl"
    seen: list[list[tuple[str, int, str]]] = []
    summary, ex = run_mission(mission, RunOptions(
        trace=str(trace), observers=[lambda rec: seen.append(live_view(rec.tree))]))
    assert summary.status == "SUCCESS" and summary.replans == 1
    records = [json.loads(line) for line in trace.read_text().splitlines()]
    assert len(records) == len(seen) == summary.ticks  # still one record per tick
    assert "tree" in records[0] and all("tree" not in r for r in records[1:])
    assert records[0]["map"]["nodes"]["I"] == [2000.0, 2000.0]
    state = TreeState()
    structure_changes = []
    for i, (rec, live) in enumerate(zip(records, seen)):
        if state.apply(rec):
            structure_changes.append(i)
        rebuilt = [(n.name, d, state.status[n.id]) for n, d in state.order()]
        assert rebuilt == live, f"tick {rec['tick']}"
    # the first record and the re-plan (which installs the new Route subtree)
    assert len(structure_changes) == 2
    replan = records[structure_changes[1]]
    assert any(e["event"] == "replanned" for e in replan["events"])
    names = [n["name"] for n in replan["tree_added"]]
    assert names[0] == "Route" and "Follow line D→E" in names
    removed = {n["id"] for n in records[0]["tree"] if n["name"] == "Follow line D→G"}
    assert removed <= set(replan["tree_removed"])


def test_snapshot_lists_depth_and_status():
    state = TreeState()
    state.apply({"tree": [{"id": 0, "name": "M", "kind": "Sequence", "parent": None, "index": 0},
                          {"id": 1, "name": "x", "kind": "X", "parent": 0, "index": 0}],
                 "changes": {"1": Status.SUCCESS.name}})
    assert state.snapshot() == [
        {"id": 0, "name": "M", "kind": "Sequence", "parent": None, "depth": 0,
         "status": "INVALID"},
        {"id": 1, "name": "x", "kind": "X", "parent": 0, "depth": 1, "status": "SUCCESS"}]
