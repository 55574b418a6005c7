"""Missions with several stops: the file, the tree (one Visit per stop), `gridbt plan`'s
legs, `order: best` against trying every order, and runs on the simulator judged by
ground truth (arrival, wait, heading, progress in the trace, pause and re-plan per stop).
"""

from __future__ import annotations

import itertools
import json
import math

import py_trees
import pytest

from gridbt.app.runner import RunOptions, run_mission
from gridbt.bt.context import Operator
from gridbt.bt.tree import build_tree
from gridbt.cli.main import main
from gridbt.executive.record import TickRecord
from gridbt.mission.legs import in_visit_order, plan_legs
from gridbt.mission.loading import Mission, load_mission
from gridbt.operator.display import screen_text
from gridbt.planning.registry import plan_from
from gridbt.world.motions import route_motions
from tests.conftest import MISSIONS, mission_path

THREE = mission_path("lab_three_stops")
LAB_GRID = MISSIONS / "grids" / "lab3x3.yaml"


def write(tmp_path, body: str, grid: str = str(LAB_GRID)) -> str:
    path = tmp_path / "m.yaml"
    path.write_text(f"name: m\ngrid: {grid}\nstart: {{node: A, heading: N}}\n{body}")
    return str(path)


def run(path: str, tmp_path, sets=(), observers=(), operator=None):
    py_trees.blackboard.Blackboard.clear()
    trace = tmp_path / "t.jsonl"
    summary, ex = run_mission(load_mission(path, list(sets)),
                              RunOptions(trace=str(trace), observers=list(observers),
                                         operator=operator))
    records = [json.loads(line) for line in trace.read_text().splitlines()]
    return summary, ex, records, [e for r in records for e in r.get("events", [])]


# ----- the file ------------------------------------------------------------------------------
def test_stops_are_read_with_their_waits_headings_and_actions(tmp_path):
    path = write(tmp_path, "stops:\n  - {node: C, wait_s: 3}\n"
                 f"  - {{node: G, heading: W, at_node: [{{use: snapshot, args: {{path: "
                 f"{tmp_path / 'g.png'}}}}}]}}\n  - A\n".replace("  - A\n", "  - {node: A}\n"))
    m = load_mission(path)
    assert [(s.node, s.heading, s.wait_s) for s in m.stops] == [
        ("C", None, 3.0), ("G", 180.0, 0.0), ("A", None, 0.0)]
    assert [a.name for a in m.stops[1].actions] == [f"Snapshot {tmp_path / 'g.png'}"]
    assert m.goal.node == "A" and m.order == "as_given"
    # with a goal as well, the goal is the last stop (and stays last with order: best)
    m = load_mission(path, ["goal={node: I}", "order=best"])
    assert m.stops[-1].node == "I" and m.ends_at_goal and m.goal.node == "I"


@pytest.mark.parametrize(("body", "message"), [
    ("stops: [{node: Q}]", "stops[0].node: 'Q' is not a node of grid lab3x3"),
    ("stops: [{node: C, heading: NE}]", "stops[0].heading: 'NE' is not a heading"),
    ("stops: [{node: C, wait_s: -1}]", "stops[0].wait_s: must be at least 0"),
    ("stops: [{node: C, waits: 1}]", "stops[0].waits: unknown key"),
    ("stops: [{node: C, at_node: [{use: nope}]}]", "stops[0].at_node[0].use: 'nope' is neither"),
    ("stops: [{node: C}]\norder: shortest", "order: 'shortest' is not one of as_given, best"),
    ("planner: dijkstra", "goal: missing required key (or give `stops`)"),
    ("stops: [" + ", ".join(["{node: B}", "{node: C}"] * 6) + "]\norder: best",
     "order: best is exact up to 10 stops, not 12: give them in the order"),
])
def test_bad_stops_exit_2_with_one_line(tmp_path, capsys, body, message):
    assert main(["plan", write(tmp_path, body + "\n")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err


# ----- the tree ------------------------------------------------------------------------------
def test_one_visit_per_stop_each_planned_when_it_starts():
    py_trees.blackboard.Blackboard.clear()
    mission = load_mission(THREE)
    tree = build_tree(mission)
    assert [c.name for c in tree.root.children] == ["Visit C", "Visit G", "Visit A"]
    for visit, node in zip(tree.root.children, "CGA", strict=True):
        assert visit.memory
        assert [c.name for c in visit.children] == [
            f"Plan route to {node}", "Guarded execution", f"At {node}?"]
        guarded = visit.children[1]
        assert [c.name for c in guarded.children][:6] == [
            "Robot guard", "Collision guard", "Battery guard", "Quit guard", "Pause",
            "Obstacle guard"]
    # before it is planned a stop's route is only its stop step
    stop_g = tree.legs[1].route.children
    assert [c.name for c in stop_g] == ["Stop at G"]
    assert [c.name for c in stop_g[0].children] == ["Reached G", "Wait 3 s"]
    doc = __import__("gridbt.bt.tree").bt.tree.__doc__
    for text in ("Visit C (Sequence, memory)", "Plan route to C", "At C?", "Stop at C"):
        assert text in doc


def test_dot_expands_every_leg(capsys):
    assert main(["dot", THREE]) == 0
    out = capsys.readouterr().out
    for name in ("Visit C", "Follow line A→B", "Stop at C", "Reached C", "Follow line H→G",
                 "Stop at G", "Wait 3 s", "Follow line D→A", "Stop at A", "At A?"):
        assert f'label="{name}' in out, name


# ----- gridbt plan ---------------------------------------------------------------------------
def test_plan_prints_each_leg_and_the_total(capsys):
    assert main(["plan", THREE, "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    legs = obj["legs"]
    assert [(leg["from"], leg["to"]) for leg in legs] == [("A", "C"), ("C", "G"), ("G", "A")]
    assert [leg["route"] for leg in legs] == [list("ABC"), list("CFIHG"), list("GDA")]
    assert [leg["cost"] for leg in legs] == [7.0, 10.0, 18.0]      # the lab's weights
    assert obj["cost"] == 35.0 == sum(leg["cost"] for leg in legs)
    assert obj["route"] == list("ABCFIHGDA")
    # H→G arrives facing W, G's heading (no last turn); the last leg turns left to S first
    assert legs[1]["motions"][-1] == "S" and legs[2]["motions"][0] == "L"
    assert obj["motions"] == [k for leg in legs for k in leg["motions"]]
    assert main(["plan", THREE]) == 0
    out = capsys.readouterr().out
    assert "leg 2 C → G (face W, wait 3 s): route C F I H G  cost 10" in out
    assert "total cost 35" in out


def test_a_leg_without_a_route_is_exit_1(tmp_path, capsys):
    path = write(tmp_path, "stops: [{node: C}, {node: G}]\nclosed_edges: [[D, G], [H, G]]\n")
    assert main(["plan", path, "--json"]) == 1
    obj = json.loads(capsys.readouterr().out)
    assert obj["cost"] is None and "G cannot be reached from C with 4 closed edges" in obj["error"]
    assert [leg["cost"] for leg in obj["legs"]] == [7.0, None]


# ----- order: best ---------------------------------------------------------------------------
def sequential_total(mission: Mission, order, planner: str) -> float:
    """A tour's cost planned leg after leg from the arrival pose, written from scratch."""
    node, heading, total = mission.start.node, mission.start.heading, 0.0
    for stop in order:
        r = plan_from(mission.grid, planner, node, heading, stop.node, stop.heading,
                      mission.control, ties=False)
        if not r.ok:
            return math.inf
        total += r.cost
        items = route_motions(mission.grid, r.route, heading, stop.heading, at=node).items
        heading = items[-1].heading_after if items else heading
        node = stop.node
    return total


@pytest.mark.parametrize("planner", ["dijkstra", "fastest"])
@pytest.mark.parametrize("goal", [None, "I"])
def test_best_order_of_five_stops_is_the_least_of_every_order(tmp_path, planner, goal):
    body = ("stops: [{node: C}, {node: G, heading: E}, {node: E}, {node: B}, {node: H}]\n"
            f"order: best\nplanner: {planner}\n" + (f"goal: {{node: {goal}}}\n" if goal else ""))
    best = in_visit_order(load_mission(write(tmp_path, body)))
    stops = sorted(best.stops, key=lambda s: s.given)
    free, last = (stops[:-1], stops[-1:]) if goal else (stops, [])
    totals = {tuple(s.node for s in p): sequential_total(best, list(p) + last, planner)
              for p in itertools.permutations(free)}
    least = min(totals.values())
    legs = plan_legs(best)
    assert sum(leg.result.cost for leg in legs) == pytest.approx(least)
    assert totals[tuple(s.node for s in best.stops[:len(free)])] == pytest.approx(least)
    if goal:
        assert best.stops[-1].node == goal
    as_given = load_mission(write(tmp_path, body.replace("order: best", "order: as_given")))
    assert sum(leg.result.cost for leg in plan_legs(as_given)) >= least - 1e-9


def test_plan_with_another_planner_orders_the_stops_for_it(tmp_path, capsys):
    path = write(tmp_path, "stops: [{node: C}, {node: G}, {node: I}]\norder: best\n")
    for planner in ("dijkstra", "fastest"):
        assert main(["plan", path, "--planner", planner, "--json"]) == 0
        obj = json.loads(capsys.readouterr().out)
        mission = in_visit_order(load_mission(path, [f"planner={planner}"]))
        assert [leg["to"] for leg in obj["legs"]] == [s.node for s in mission.stops]
        assert obj["cost"] == pytest.approx(sum(leg.result.cost for leg in plan_legs(mission)))


def test_loading_plans_nothing_and_the_run_orders_the_stops_once(tmp_path, monkeypatch):
    """`order: best` is resolved when the legs are planned, not when the file is read; the
    loaded mission keeps its stops as given, the ordered one is a new mission."""
    import gridbt.mission.order as order
    import gridbt.planning.registry as registry

    path = write(tmp_path, "stops: [{node: C}, {node: G}, {node: I}]\norder: best\n")
    calls: list[str] = []
    real = registry.plan_from

    def counting(*a, **k):
        calls.append(a[2] if len(a) > 2 else "?")
        return real(*a, **k)

    monkeypatch.setattr(registry, "plan_from", counting)
    monkeypatch.setattr(order, "plan_from", counting)
    mission = load_mission(path)
    assert calls == [] and not mission.visit_ordered
    assert [s.node for s in mission.stops] == ["C", "G", "I"]
    ordered = in_visit_order(mission)
    assert ordered.visit_ordered and ordered is not mission and calls
    assert [s.node for s in mission.stops] == ["C", "G", "I"]       # the loaded one unchanged
    assert ordered.goal == ordered.stops[-1].pose
    with pytest.raises(ValueError, match="visit order"):
        build_tree(mission)


@pytest.mark.parametrize("path", ["LAB", "THREE"])
def test_a_run_plans_each_leg_once_before_the_robot_moves(path, tmp_path, monkeypatch):
    """`gridbt run` plans every leg once (to check it) and the tree starts each leg on
    that plan: nothing is planned again unless something is blocked or the robot arrived
    otherwise than planned."""
    import gridbt.mission.legs as legs
    from tests.conftest import LAB

    calls: list[tuple[str, str]] = []
    real = legs.plan_from

    def counting(grid, planner, start, heading, goal, *a, **k):
        calls.append((start, goal))
        return real(grid, planner, start, heading, goal, *a, **k)

    monkeypatch.setattr(legs, "plan_from", counting)
    mission = load_mission(LAB if path == "LAB" else THREE)
    summary, _ = run_mission(mission, RunOptions())
    assert summary.status == "SUCCESS" and summary.replans == 0
    assert len(calls) == len(mission.destinations)
    assert len(set(calls)) == len(calls)


# ----- runs -----------------------------------------------------------------------------------
def test_three_stop_lab_mission_succeeds_in_the_simulator(tmp_path):
    screens: list[str] = []

    def screen_on_the_way_to_g(rec: TickRecord) -> None:
        if not screens and rec.edge == ("F", "I"):
            screens.append(screen_text(rec, 120, 40))

    summary, ex, records, events = run(THREE, tmp_path, observers=[screen_on_the_way_to_g])
    assert summary.status == "SUCCESS", summary.reason
    assert summary.final_node == "A" and summary.route == list("ABCFIHGDA")
    stops = summary.to_json()["stops"]
    assert [(s["stop"], s["node"], s["reached"]) for s in stops] == [
        (1, "C", True), (2, "G", True), (3, "A", True)]
    times = [s["arrived_s"] for s in stops]
    assert times == sorted(times) and times[-1] <= summary.time_s
    assert all(s["measured_by"] == "truth" and s["error_mm"] < 30.0 for s in stops)
    assert abs(stops[1]["heading_error_deg"]) < 3.0      # G: facing west
    # the 3 s wait at G, with the robot standing still (ground truth)
    started = next(e for e in events if e["event"] == "wait started")
    done = next(e for e in events if e["event"] == "wait done")
    assert done["waited_s"] == pytest.approx(3.0, abs=0.06)
    still = [r for r in records if started["t"] + 0.3 <= r["t"] + ex.start_time < done["t"]]
    assert still and all(r["setpoint"] == [0.0, 0.0, 0.0] for r in still)
    assert math.dist(still[0]["truth"], still[-1]["truth"]) < 2.0
    # each stop was planned when its Visit started, from where the robot stood
    planned = [e for e in events if e["event"] == "planned"]
    assert [e["route"][0] for e in planned] == ["A", "C", "G"]
    # progress in the trace: the stop, stops done and left, last and next node
    prog = [r["progress"] for r in records]
    assert [p["stops_done"] for p in prog] == sorted(p["stops_done"] for p in prog)
    assert prog[0]["stop"] == "C" and prog[-1] == {
        "last_node": "A", "next_node": None, "edge": None, "stop": "A", "stops_done": 3,
        "stops_left": 0, "replanned": False}
    on_cf = next(p for p in prog if p["edge"] == ["C", "F"])
    assert (on_cf["last_node"], on_cf["next_node"], on_cf["stop"], on_cf["stops_done"]) == (
        "C", "F", "G", 1)
    turning = next(r["progress"] for r in records if r["active"] == "Turn left at I")
    assert (turning["last_node"], turning["next_node"], turning["edge"]) == ("I", "H", None)
    # the live display on F→I: on the way from C to G
    screen = screens[0]
    assert "stops 1 done, 2 left (to G)" in screen and "next " in screen
    assert "Visit G" in screen and "Plan route to G  C F I H G" in screen
    assert "re-planned" not in screen


def test_a_pause_during_a_stop_wait_resumes_the_wait(tmp_path):
    paused: list[float] = []

    operator = Operator()

    def pause_in_wait(rec: TickRecord) -> None:
        now = rec.t
        if not paused and any(e["event"] == "wait started" for e in rec.events):
            operator.pause()
            paused.append(now)
        elif len(paused) == 1 and now >= paused[0] + 2.0:
            operator.resume()
            paused.append(now)

    path = write(tmp_path, "stops: [{node: D, wait_s: 2}, {node: G}]\n")
    summary, ex, records, events = run(path, tmp_path, observers=[pause_in_wait],
                                       operator=operator)
    assert summary.status == "SUCCESS" and len(paused) == 2
    kinds = [e["event"] for e in events]
    assert kinds.count("wait started") == 1 and kinds.count("wait resumed") == 1
    done = next(e for e in events if e["event"] == "wait done")
    assert done["waited_s"] == pytest.approx(2.0, abs=0.06)    # running time only
    assert done["t"] - paused[0] >= 2.0 + 2.0 - 0.06             # and the pause on top
    assert [s["node"] for s in summary.to_json()["stops"] if s["reached"]] == ["D", "G"]


@pytest.mark.slow
def test_an_obstacle_re_plans_the_leg_it_is_on(tmp_path):
    sets = ["stops=[{node: H}]", "goal={node: I}"]
    summary, ex, records, events = run(mission_path("lab_obstacle_dg"), tmp_path, sets)
    assert summary.status == "SUCCESS" and summary.replans == 1
    replanned = next(e for e in events if e["event"] == "replanned")
    assert replanned["route"][0] == "D" and replanned["route"][-1] == "H"
    prog = [r["progress"] for r in records]
    first = [p for p in prog if p["stop"] == "H"]
    second = [p for p in prog if p["stop"] == "I"]
    assert not first[0]["replanned"] and first[-1]["replanned"]
    assert second and not any(p["replanned"] for p in second)
    assert ex.mtree.abandoned() == [True, False, False]
