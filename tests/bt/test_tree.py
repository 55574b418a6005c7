"""The mission tree's shape, its names, and re-planning's route swap (display: test_display)."""

from __future__ import annotations

import py_trees
from py_trees.composites import Selector, Sequence

from gridbt.bt.tree import build_tree
from gridbt.mission.legs import route_planner
from gridbt.mission.loading import load_mission
from tests.conftest import LAB


def lab_tree():
    py_trees.blackboard.Blackboard.clear()
    mission = load_mission(LAB)
    _, motions = route_planner(mission)("A", 90.0, ())
    return mission, build_tree(mission, motions)


def test_tree_shape_follows_the_design():
    mission, tree = lab_tree()
    root = tree.root
    assert isinstance(root, Sequence) and root.memory and root.name == "Mission"
    assert [c.name for c in root.children] == ["Plan route", "Guarded execution", "At goal I?"]
    guarded = root.children[1]
    assert isinstance(guarded, Selector) and not guarded.memory
    assert [c.name for c in guarded.children] == [
        "Robot guard", "Collision guard", "Battery guard", "Quit guard", "Pause",
        "Obstacle guard", "Route"]
    for guard, (question, action) in zip(guarded.children[:6], [
            ("Refused or stalled?", "Safe stop (refused or stalled)"),
            ("Collision?", "Safe stop (collision)"), ("Battery low?", "Safe stop (battery low)"),
            ("Quit requested?", "Safe stop (quit)"), ("Paused?", "Hold still"),
            ("Obstacle ahead?", "Avoid obstacle")]):
        assert [c.name for c in guard.children] == [question, action]
    avoid = guarded.children[5].children[1]
    assert isinstance(avoid, Sequence) and avoid.memory
    assert [c.name for c in avoid.children] == [
        "Latch obstacle", "Wait for the way to clear", "Block edge", "Back off to the node",
        "Re-plan or stop"]
    route = guarded.children[-1]
    assert route.memory
    assert [c.name for c in route.children] == [
        "Follow line A→D", "Follow line D→G", "Turn right at G", "Follow line G→H",
        "Follow line H→I"]


def test_install_replaces_the_route_subtree():
    mission, tree = lab_tree()
    old = tree.route
    result, motions = route_planner(mission)("E", 90.0, ())
    assert result.route == ["E", "F", "I"]
    tree.install(motions, result.route)
    assert tree.route is not old and tree.guarded.children[-1] is tree.route
    assert [c.name for c in tree.route.children] == [
        "Turn right at E", "Follow line E→F", "Turn left at F", "Follow line F→I"]
    assert tree.routes[-1] == result.route


def test_the_drawing_in_the_module_doc_is_the_tree():
    import gridbt.bt.tree

    mission, tree = lab_tree()
    doc = gridbt.bt.tree.__doc__ or ""
    guarded = tree.guarded
    for guard in guarded.children[:5]:
        question, action = (c.name for c in guard.children)
        assert f"{guard.name}:" in doc and question in doc and action in doc, guard.name
    for name in ("Mission (Sequence, memory)", "Plan route", "Guarded execution (Selector",
                 "Route (Sequence, memory)", "At goal I?"):
        assert name in doc, name

