"""Behaviour plugins from the mission file: guards, actions at nodes, the built-ins, bad `use:`."""

from __future__ import annotations

import json
import textwrap
from importlib.metadata import EntryPoint

import cv2
import py_trees
import pytest
from py_trees.common import Status

from gridbt.app.compose import make_simulator
from gridbt.app.runner import RunOptions, run_mission
from gridbt.bt.context import NavState
from gridbt.bt.node_actions import Signal, Wait
from gridbt.bt.skills.at_node import NodeActions
from gridbt.bt.tree import Route, build_tree
from gridbt.cli.main import main
from gridbt.executive.loop import OperatorScript
from gridbt.mission.legs import route_planner
from gridbt.mission.loading import load_mission
from gridbt.mission.plugins import ENTRY_POINT_GROUP
from gridbt.testing import FakeBase, robot_context, tick, tick_until
from tests.conftest import MISSIONS

GRID = str(MISSIONS / "grids" / "lab3x3.yaml")

PLUGIN = '''
from py_trees.common import Status
from gridbt.bt.context import RobotBehaviour


class Always(RobotBehaviour):
    """A guard that always trips."""
    def update(self):
        return Status.SUCCESS


class Never(RobotBehaviour):
    def update(self):
        return Status.FAILURE


class Boom(RobotBehaviour):
    """A node action with a bug."""
    def update(self):
        raise RuntimeError("the plugin broke")


class NeedsLevel(RobotBehaviour):
    def __init__(self, name, level):
        super().__init__(name)
        self.level = level

    def update(self):
        return Status.SUCCESS


class NotABehaviour:
    pass
'''


def mission_file(tmp_path, behaviours: str, extra: str = "") -> str:
    """A lab mission with a `behaviours:` section, and the plugin module beside it."""
    (tmp_path / "labplug.py").write_text(PLUGIN)
    path = tmp_path / "m.yaml"
    path.write_text(f"name: plug\ngrid: {GRID}\nstart: {{node: A, heading: N}}\n"
                    f"goal: {{node: I}}\n{extra}behaviours:\n"
                    + textwrap.indent(textwrap.dedent(behaviours).strip() + "\n", "  "))
    return str(path)


def records_of(trace) -> list[dict]:
    return [json.loads(line) for line in trace.read_text().splitlines()]


def active_seconds(records: list[dict], name: str, dt: float = 0.05) -> float:
    return sum(dt for r in records if r["active"] == name)


# ----- actions at nodes ------------------------------------------------------------------
def test_a_wait_at_h_shows_two_seconds_in_the_trace(tmp_path):
    path = mission_file(tmp_path, "at_nodes: {H: [{use: wait, args: {seconds: 2}}]}")
    trace = tmp_path / "t.jsonl"
    summary, ex = run_mission(load_mission(path), RunOptions(trace=str(trace)))
    assert summary.status == "SUCCESS"
    recs = records_of(trace)
    assert active_seconds(recs, "Wait 2 s") == pytest.approx(2.0, abs=0.051)
    events = {e["event"]: e for r in recs for e in r.get("events", [])}
    assert events["wait done"]["waited_s"] == pytest.approx(2.0, abs=0.051)
    waiting = [r for r in recs if r["active"] == "Wait 2 s"]
    assert all(r["setpoint"] == [0.0, 0.0, 0.0] for r in waiting)
    assert all(r["node"] == "H" and r["edge"] is None for r in waiting)
    # the wait sits between arriving at H and leaving it
    names = [r["active"] for r in recs]
    assert names.index("Wait 2 s") > names.index("Follow line G→H")
    assert names.index("Follow line H→I") > max(i for i, n in enumerate(names) if n == "Wait 2 s")


def test_a_pause_during_the_wait_resumes_it(tmp_path):
    path = mission_file(tmp_path, "at_nodes: {H: [{use: wait, args: {seconds: 2}}]}")
    plain = tmp_path / "plain.jsonl"
    run_mission(load_mission(path), RunOptions(trace=str(plain)))
    start = next(r["t"] for r in records_of(plain) if r["active"] == "Wait 2 s")
    trace = tmp_path / "t.jsonl"
    script = OperatorScript([(start + 0.8, "pause"), (start + 3.8, "resume")])
    summary, ex = run_mission(load_mission(path),
                              RunOptions(trace=str(trace), observers=[script]))
    assert summary.status == "SUCCESS"
    recs = records_of(trace)
    assert active_seconds(recs, "Wait 2 s") == pytest.approx(2.0, abs=0.051)  # not 2.8
    assert active_seconds(recs, "Hold still") == pytest.approx(3.0, abs=0.11)
    events = [e for r in recs for e in r.get("events", [])]
    resumed = next(e for e in events if e["event"] == "wait resumed")
    assert resumed["remaining_s"] == pytest.approx(1.2, abs=0.051)
    assert [e["event"] for e in events].count("wait done") == 1


def test_actions_run_in_order_once_and_show_in_dot(tmp_path, capsys):
    png = tmp_path / "h.png"
    path = mission_file(tmp_path, f"""
        at_nodes:
          H:
            - {{use: snapshot, args: {{path: "{png}"}}}}
            - {{use: signal, name: Lamp on, args: {{output: 3, pulse_s: 0.3}}}}
          G: [{{use: "labplug:Always", name: Check G}}]
        """)
    assert main(["dot", path]) == 0
    dot = capsys.readouterr().out
    for label in ("At H", f"Snapshot {png}", "Lamp on", "At G", "Check G"):
        assert label in dot, label
    trace = tmp_path / "t.jsonl"
    summary, ex = run_mission(load_mission(path), RunOptions(trace=str(trace)))
    assert summary.status == "SUCCESS"
    image = cv2.imread(str(png))
    assert image is not None and image.shape == (120, 160, 3)
    events = [e for r in records_of(trace) for e in r.get("events", [])]
    kinds = [e["event"] for e in events if e["event"] in ("snapshot", "signal", "node actions")]
    assert kinds == ["node actions", "node actions", "snapshot", "signal", "signal"]
    on, off = (e for e in events if e["event"] == "signal")
    assert (on["output"], on["on"], off["on"]) == (3, True, False)
    assert off["t"] - on["t"] == pytest.approx(0.3, abs=0.051)


def test_the_simulator_logs_a_signal():
    sim = make_simulator(load_mission(MISSIONS / "lab_a_to_i.yaml"))
    sim.clock.advance(1.0)
    sim.base.set_output(3, True)
    sim.clock.advance(0.5)
    sim.base.set_output(3, False)
    assert sim.output_log == [(1.0, 3, True), (1.5, 3, False)] and sim.digital_outputs == 0


def test_signal_needs_a_base_with_outputs():
    class NoOutputs:
        def __init__(self, base):
            self.read, self.set_velocity, self.stop = base.read, base.set_velocity, base.stop

        def close(self):
            pass

    ctx = robot_context()
    ctx.base = NoOutputs(ctx.base)
    signal = Signal(name="Signal output 1", output=1)
    signal.setup(context=ctx)
    with pytest.raises(Exception, match="has no digital outputs"):
        tick(signal, ctx)


def test_wait_and_signal_resume_after_an_interruption():
    ctx = robot_context(base=FakeBase())
    wait = Wait(name="Wait 1 s", seconds=1.0)
    wait.setup(context=ctx)
    tick_until(wait, lambda b: ctx.clock.now() >= 0.6, max_ticks=50)
    wait.stop(Status.INVALID)             # a pause
    ctx.clock.advance(5.0)
    n = tick_until(wait, lambda b: b.status == Status.SUCCESS, max_ticks=50)
    assert n == pytest.approx(9, abs=1)   # the remaining 0.4 s at 20 Hz
    signal = Signal(name="Signal output 2", output=2, pulse_s=0.5)
    signal.setup(context=ctx)
    tick(signal, ctx)
    ctx.clock.advance(0.2)
    tick(signal, ctx)
    signal.stop(Status.INVALID)
    assert [o[1:] for o in ctx.base.outputs] == [(2, True), (2, False)]
    tick_until(signal, lambda b: b.status == Status.SUCCESS, max_ticks=20)
    outs = ctx.base.outputs
    assert [o[1:] for o in outs] == [(2, True), (2, False), (2, True), (2, False)]
    assert outs[3][0] - outs[2][0] == pytest.approx(0.3, abs=0.051)  # the rest of the pulse


# ----- guards ----------------------------------------------------------------------------
@pytest.mark.parametrize("priority, after", [
    ("first", None), ("after battery", "Battery guard"), ("before pause", "Quit guard"),
    ("after obstacle", "Obstacle guard"), ("last", "Obstacle guard"),
])
def test_guards_go_where_their_priority_says(tmp_path, priority, after):
    path = mission_file(tmp_path, f"guards: [{{use: 'labplug:Never', priority: {priority}}}]")
    names = [c.name for c in build_tree(load_mission(path)).guarded.children]
    i = names.index("Never guard")
    assert (names[i - 1] if i else None) == after
    assert names[-1] == "Route" and len(names) == 8


def test_a_guard_that_trips_stops_the_mission_with_its_reason(tmp_path):
    path = mission_file(tmp_path, "guards: [{use: 'labplug:Always', reason: lab closed}]")
    trace = tmp_path / "t.jsonl"
    summary, ex = run_mission(load_mission(path), RunOptions(trace=str(trace)))
    assert (summary.status, summary.reason) == ("FAILURE", "lab closed")
    last = records_of(trace)[-1]
    assert last["setpoint"] == [0.0, 0.0, 0.0] and last["reason"] == "lab closed"
    default = mission_file(tmp_path, "guards: [{use: 'labplug:Always'}]")
    assert run_mission(load_mission(default))[0].reason == "Always"


def test_a_plugin_that_raises_ends_in_a_safe_stop_with_its_traceback(tmp_path):
    path = mission_file(tmp_path, "at_nodes: {D: [{use: 'labplug:Boom'}]}")
    trace = tmp_path / "t.jsonl"
    summary, _ = run_mission(load_mission(path), RunOptions(trace=str(trace)))
    assert summary.status == "FAILURE"
    assert summary.reason == "error: RuntimeError: the plugin broke"
    last = records_of(trace)[-1]
    assert "Traceback" in last["error"] and "labplug.py" in last["error"]
    assert last["setpoint"] == [0.0, 0.0, 0.0] and last["active"] in (None, "Boom")


def test_a_registered_name_is_found_by_its_entry_point(tmp_path, monkeypatch):
    import importlib.metadata

    mission_file(tmp_path, "guards: []")
    monkeypatch.syspath_prepend(str(tmp_path))
    eps = importlib.metadata.EntryPoints(
        [EntryPoint("lab-always", "labplug:Always", ENTRY_POINT_GROUP)])
    real = importlib.metadata.entry_points

    def entry_points(**kw):
        return eps.select(**kw) if kw.get("group") == ENTRY_POINT_GROUP else real(**kw)

    monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)
    path = mission_file(tmp_path, "guards: [{use: lab-always}]")
    assert run_mission(load_mission(path))[0].reason == "Always"


# ----- bad input ---------------------------------------------------------------------------
@pytest.mark.parametrize("behaviours, key, needle", [
    ("guards: [{use: 'nolab.guards:X'}]", "behaviours.guards[0].use",
     "no module named 'nolab.guards'"),
    ("guards: [{use: 'labplug:Missing'}]", "behaviours.guards[0].use",
     "module 'labplug' has no class 'Missing'"),
    ("guards: [{use: 'labplug:NotABehaviour'}]", "behaviours.guards[0].use",
     "is not a py_trees Behaviour class"),
    ("guards: [{use: nonesuch}]", "behaviours.guards[0].use",
     "'nonesuch' is neither module:Class nor a registered behaviour"),
    ("guards: [{use: 'labplug:NeedsLevel'}]", "behaviours.guards[0].args",
     "missing 1 required"),
    ("at_nodes: {H: [{use: wait, args: {seconds: soon}}]}",
     "behaviours.at_nodes.H[0].args.seconds", "expected a number, got 'soon'"),
    ("at_nodes: {H: [{use: wait, args: {second: 2}}]}",
     "behaviours.at_nodes.H[0].args.second", "unknown key"),
    ("at_nodes: {H: [{use: wait}]}", "behaviours.at_nodes.H[0].args.seconds",
     "missing required key"),
    ("at_nodes: {Z: [{use: wait, args: {seconds: 1}}]}", "behaviours.at_nodes.Z",
     "'Z' is not a node of grid lab3x3"),
    ("at_nodes: {H: [{use: snapshot, args: {path: /no/such/dir/h.png}}]}",
     "behaviours.at_nodes.H[0].args.path", "does not exist"),
    ("guards: [{use: 'labplug:Never', priority: sometimes}]", "behaviours.guards[0].priority",
     "'sometimes' is not a priority"),
    ("guards: [{use: 'labplug:Never', colour: red}]", "behaviours.guards[0].colour",
     "unknown key"),
])
def test_a_bad_entry_is_exit_2_with_one_line_naming_the_key(tmp_path, capsys, behaviours,
                                                            key, needle):
    path = mission_file(tmp_path, behaviours)
    code = main(["run", path, "--json"])
    out, err = capsys.readouterr()
    assert code == 2 and json.loads(out)["error"] == err.removeprefix("gridbt: error: ").strip()
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert f"{path}: {key}: " in err and needle in err, err


# ----- the Route rule ------------------------------------------------------------------------
def test_the_route_refuses_a_member_that_would_run_again_after_a_pause():
    bare = py_trees.behaviours.Success(name="Take photo")
    with pytest.raises(TypeError, match=r"'Take photo' \(Success\) is not a route step.*"
                                        r"runs again after a pause"):
        Route([bare])
    mission = load_mission(MISSIONS / "lab_a_to_i.yaml")
    _, motions = route_planner(mission)("A", 90.0, ())
    tree = build_tree(mission, motions)
    with pytest.raises(TypeError, match="not a route step"):
        tree.route.add_child(bare)
    with pytest.raises(TypeError, match="has index 0, which another step"):
        tree.route.add_child(NodeActions(0, "D", [py_trees.behaviours.Success(name="x")]))
    tree.route.add_child(NodeActions(len(tree.route.children), "I", [bare]))  # fine


def test_a_finished_node_step_is_not_run_again_after_a_pause():
    ctx = robot_context(nav=NavState("H", 0.0))
    wait = Wait(name="Wait 0.1 s", seconds=0.1)
    step = NodeActions(3, "H", [py_trees.behaviours.Success(name="Photo"), wait])
    for node in step.iterate():
        node.setup(context=ctx)
    tick_until(step, lambda b: b.status == Status.SUCCESS, max_ticks=10)
    events = len(ctx.events)
    step.stop(Status.INVALID)
    assert tick(step, ctx) == Status.SUCCESS and len(ctx.events) == events  # done: skipped


def test_the_live_display_shows_a_plugin_while_it_runs(tmp_path):
    import io

    from rich.console import Console

    from gridbt.operator.display import LiveDisplay

    path = mission_file(tmp_path, "at_nodes: {H: [{use: wait, args: {seconds: 2}}]}")
    display, shots = LiveDisplay(fps=1000.0), []

    def grab(rec):
        if rec.active == "Wait 2 s" and not shots:
            console = Console(file=io.StringIO(), width=120, force_terminal=False)
            console.print(display.render(rec))
            shots.append(console.file.getvalue())

    run_mission(load_mission(path), RunOptions(observers=[grab]))
    assert shots and "At H" in shots[0] and "Wait 2 s" in shots[0]
