"""Edge rules in grid files: speed limits, penalties, classes, closed and one-way edges.

Every planner honours them (checked against networkx on random grids with random rules),
`fastest` times an edge at its speed limit, `closed_edges` closes edges for one mission,
and the line follower never commands more than an edge's limit (a simulator run).
"""

from __future__ import annotations

import json
import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gridbt.app.runner import RunOptions, run_mission
from gridbt.cli.main import main
from gridbt.control.config import ControlConfig
from gridbt.errors import ConfigError
from gridbt.mission.loading import load_mission
from gridbt.planning.registry import PLANNERS, plan_from
from gridbt.world.edgerules import EdgeRules
from gridbt.world.grid import Grid
from gridbt.world.gridfile import grid_data, grid_from_data

OPTIMAL = ("dijkstra", "bfs", "dfs", "astar")


def layout(extra: str = "") -> Grid:
    import yaml

    return grid_from_data(yaml.safe_load("name: g\nlayout: {rows: 3, cols: 3}\n" + extra))


# ----- the two forms ---------------------------------------------------------------------
def test_rules_in_the_edges_form():
    grid = grid_from_data({
        "name": "g", "nodes": {"A": [0, 0], "D": [0, 1000], "G": [0, 2000]},
        "edge_classes": {"door": {"speed_limit_mm_s": 80, "penalty": 1}},
        "edges": [["A", "D", 1, {"both": True, "speed_limit_mm_s": 100}],
                  ["D", "G", 2, {"class": "door", "penalty": 3}],
                  {"from": "G", "to": "D", "weight": 2, "closed": True, "speed_limit_pct": 25}]})
    assert grid.rule("A", "D").speed_limit_mm_s == 100 == grid.rule("D", "A").speed_limit_mm_s
    dg = grid.rule("D", "G")
    assert (dg.edge_class, dg.speed_limit_mm_s, dg.penalty) == ("door", 80, 3)  # own wins
    assert grid.closed == [("G", "D")]
    assert grid.edge("D", "G").weight == 5 and grid.cost.tolist() == [1, 1, 2, 2]
    assert grid.edge_speed_mm_s("G", "D", 200) == 50 == grid.edge_speed_mm_s("G", "D", 400) / 2
    assert grid.edge_speed_mm_s("A", "D", 60) == 60
    assert plan_from(grid, "dijkstra", "G", 270.0, "A").ok is False  # G→D is closed


def test_rules_in_the_layout_form_with_one_way_edges():
    grid = layout("edge_rules:\n"
                  "  - {edge: [D, G], both: true, speed_limit_mm_s: 100}\n"
                  "  - {edge: [A, B], one_way: true, penalty: 2}\n"
                  "  - {edge: [E, H], class: ramp}\n")
    assert grid.edge("B", "A") is None and grid.edge("A", "B").weight == 3
    assert grid.edge_speed_mm_s("G", "D", 200) == 100
    assert grid.rule("E", "H").edge_class == "ramp" and grid.rule("H", "E").edge_class is None
    assert len(grid.src) == 23
    # written back as data, the grid reads in the same
    again = grid_from_data(grid_data(grid))
    assert sorted((e.src, e.dst, e.weight, e.length_mm) for e in again.edges()) == \
        sorted((e.src, e.dst, e.weight, e.length_mm) for e in grid.edges())
    assert all(again.rule(e.src, e.dst) == grid.rule(e.src, e.dst) for e in grid.edges())


@pytest.mark.parametrize(("extra", "message"), [
    ("edge_rules: [{edge: [D, G], speed: 3}]", "edge_rules[0].speed: unknown key"),
    ("edge_rules: [{edge: [D, I]}]", "edge_rules[0].edge: there is no edge D→I"),
    ("edge_rules: [{edge: [D, Q]}]", "edge_rules[0].edge: 'Q' is not a node"),
    ("edge_rules: [{edge: [D, G], speed_limit_pct: 150}]",
     "edge_rules[0].speed_limit_pct: must be more than 0 and at most 100"),
    ("edge_rules: [{edge: [D, G], speed_limit_mm_s: 0}]",
     "edge_rules[0].speed_limit_mm_s: must be greater than 0"),
    ("edge_rules: [{edge: [D, G], penalty: -1}]", "edge_rules[0].penalty: must be at least 0"),
    ("edge_rules: [{edge: [D, G], closed: 1}]", "edge_rules[0].closed: expected true or false"),
    ("edge_rules: [{edge: [D, G], both: true, one_way: true}]", "cannot both be true"),
    ("edge_rules: [{edge: [D, G], both: true}, {edge: [G, D], penalty: 1}]",
     "edge_rules[1]: edge G→D has a rule already (edge_rules[0])"),
    ("edge_rules: [{edge: [D, G], one_way: true}, {edge: [G, D], penalty: 1}]",
     "edge_rules[1]: edge G→D is taken away by a one_way rule"),
    ("edge_classes: {door: {penalty: 1}}", "edge_classes.door: no edge has this class"),
    ("edge_classes: {door: {class: x}}", "edge_classes.door.class: unknown key"),
    ("at_nodes: {Q: [{use: wait}]}", "at_nodes.Q: 'Q' is not a node"),
])
def test_bad_rules_are_one_line_errors(extra, message):
    with pytest.raises(ConfigError) as exc:
        layout(extra)
    assert message in str(exc.value) and "\n" not in str(exc.value)


# ----- every planner honours them --------------------------------------------------------
@st.composite
def ruled_grids(draw):
    """A 3×3 lattice, random integer weights, random penalties, closures and speed limits."""
    base = Grid.from_layout(3, 3)
    n = len(base.src)
    weights = np.array(draw(st.lists(st.integers(1, 3), min_size=n, max_size=n)), float)
    rules = EdgeRules(n)
    for e in draw(st.lists(st.integers(0, n - 1), max_size=6)):
        rules.penalty[e] = draw(st.integers(1, 4))
    for e in draw(st.lists(st.integers(0, n - 1), max_size=5)):
        rules.closed[e] = True
    for e in draw(st.lists(st.integers(0, n - 1), max_size=5)):
        rules.speed_limit_mm_s[e] = draw(st.sampled_from([20.0, 50.0, 100.0, 400.0]))
    grid = Grid("rand", base.names, base.xy, base.src, base.dst, weights, base.length,
                presorted=True, rules=rules)
    s, t = draw(st.permutations(range(9)))[:2]
    return grid, grid.names[s], grid.names[t], weights, rules


def oracle(grid: Grid, weights: np.ndarray, rules: EdgeRules, speed: float) -> nx.DiGraph:
    """The rules applied from their definition: closed edges left out, penalty added to
    the weight, time at min(cruise, limit)."""
    g = nx.DiGraph()
    g.add_nodes_from(grid.names)
    for e in range(len(grid.src)):
        if rules.closed[e]:
            continue
        a, b = grid.names[grid.src[e]], grid.names[grid.dst[e]]
        g.add_edge(a, b, weight=weights[e] + rules.penalty[e],
                   time=1000.0 / min(speed, rules.speed_limit_mm_s[e]) + rules.penalty[e])
    return g


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ruled_grids())
def test_every_planner_honours_closed_edges_and_penalties(case):
    grid, s, t, weights, rules = case
    g = oracle(grid, weights, rules, 200.0)
    closed = set(grid.closed)
    reachable = nx.has_path(g, s, t)
    for name in PLANNERS:
        r = plan_from(grid, name, s, 90.0, t)
        assert not closed & set(zip(r.route, r.route[1:])), name
        if name in OPTIMAL:
            assert r.ok == reachable, name
            if reachable:
                assert math.isclose(r.cost, nx.dijkstra_path_length(g, s, t)), name
        elif r.ok and name == "greedy":  # fastest's cost is time: the next test
            assert math.isclose(r.cost, nx.path_weight(g, r.route, "weight")), name


#: The pace these tests reckon times with (the defaults may change): 200 mm/s, 90°/s.
LAB_PACE = ControlConfig(speed_mm_s=200.0, turn_speed_deg_s=90.0)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ruled_grids(), st.sampled_from([0.0, 90.0, 180.0, 270.0]))
def test_fastest_times_each_edge_at_its_speed_limit(case, h0):
    grid, s, t, weights, rules = case
    g = oracle(grid, weights, rules, 200.0)
    sg = nx.DiGraph()
    for n in g.nodes:
        for k in range(4):
            sg.add_edge((n, k), (n, (k + 1) % 4), weight=1.0)   # 90° at 90°/s
            sg.add_edge((n, k), (n, (k - 1) % 4), weight=1.0)
    for a, b, d in g.edges(data=True):
        (xa, ya), (xb, yb) = grid.position(a), grid.position(b)
        k = round(math.degrees(math.atan2(yb - ya, xb - xa)) / 90.0) % 4
        sg.add_edge((a, k), (b, k), weight=d["time"])
    dist = nx.single_source_dijkstra_path_length(sg, (s, int(h0 // 90)))
    best = min((dist[(t, k)] for k in range(4) if (t, k) in dist), default=math.inf)
    r = plan_from(grid, "fastest", s, h0, t, None, LAB_PACE)
    assert r.ok == math.isfinite(best)
    if r.ok:
        assert math.isclose(r.cost, best)
        assert not set(grid.closed) & set(zip(r.route, r.route[1:]))


def test_fastest_avoids_a_slow_edge_only_when_a_detour_is_quicker():
    # At 200 mm/s and 90°/s, A facing N to G: A→D→G is 2 m. At 100 mm/s on D→G: 5 + 10 =
    # 15 s; a detour (A D E H G or A B E H G) takes 4 × 5 s + 3 quarter turns = 23 s. At
    # 20 mm/s D→G takes 50 s.
    detours = (list("ABEHG"), list("ADEHG"))
    for limit, routes, cost in ((100, [list("ADG")], 15.0), (20, detours, 23.0)):
        grid = layout(f"edge_rules: [{{edge: [D, G], both: true, speed_limit_mm_s: {limit}}}]")
        r = plan_from(grid, "fastest", "A", 90.0, "G", control=LAB_PACE)
        assert r.route in routes and r.cost == pytest.approx(cost), limit
    # the same limit as Nav2's percentage of control.speed_mm_s (200): 10 % = 20 mm/s
    grid = layout("edge_rules: [{edge: [D, G], both: true, speed_limit_pct: 10}]")
    assert plan_from(grid, "fastest", "A", 90.0, "G", control=LAB_PACE).route in detours
    # dijkstra goes by weight, not time: the slow edge stays on its route
    assert plan_from(grid, "dijkstra", "A", 90.0, "G").route == list("ADG")


# ----- a mission's classes and closed edges ----------------------------------------------
def write_mission(tmp_path, grid_extra: str = "", extra: str = "") -> str:
    (tmp_path / "g.yaml").write_text("name: g\nlayout: {rows: 3, cols: 3}\n" + grid_extra)
    (tmp_path / "m.yaml").write_text("name: m\ngrid: g.yaml\nstart: {node: A, heading: N}\n"
                                     "goal: {node: G}\n" + extra)
    return str(tmp_path / "m.yaml")


def plan_json(capsys, *argv: str) -> tuple[int, dict]:
    code = main(["plan", *argv, "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_closed_edges_for_one_run_and_class_costs(tmp_path, capsys):
    path = write_mission(tmp_path, "edge_rules: [{edge: [D, G], both: true, class: door}]\n")
    assert plan_json(capsys, path)[1]["route"] == list("ADG")
    around = (list("ABEHG"), list("ADEHG"))
    code, obj = plan_json(capsys, path, "--set", "closed_edges=[[D,G]]")
    assert code == 0 and obj["route"] in around and obj["cost"] == 4
    code, obj = plan_json(capsys, path, "--set", "class_costs={door: 3}")
    assert obj["route"] in around and obj["cost"] == 4    # A→D→G costs 2 + 3: around the door
    # closed both ways, and never planned by any planner
    mission = load_mission(path, ["closed_edges=[[G,D]]"])
    assert mission.grid.closed == [("D", "G"), ("G", "D")]
    for name in PLANNERS:
        r = plan_from(mission.grid, name, "A", 90.0, "G")
        assert ("D", "G") not in set(zip(r.route, r.route[1:])), name
    # the grid file itself is unchanged
    assert load_mission(path).grid.closed == []


@pytest.mark.parametrize(("sets", "message"), [
    ("closed_edges=[[D,I]]", "closed_edges[0]: grid g has no edge between D and I"),
    ("closed_edges=[[D,Q]]", "closed_edges[0]: 'Q' is not a node of grid g"),
    ("closed_edges=[D,G]", "closed_edges[0]: expected a list"),
    ("class_costs={lift: 2}", "class_costs.lift: no edge of grid g has this class"),
    ("class_costs={door: -2}", "class_costs.door: must be at least 0"),
])
def test_bad_closed_edges_and_class_costs_exit_2(tmp_path, capsys, sets, message):
    path = write_mission(tmp_path, "edge_rules: [{edge: [D, G], class: door}]\n")
    assert main(["plan", path, "--set", sets]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err


# ----- the controller obeys the limit ------------------------------------------------------
def test_an_edge_with_a_speed_limit_is_driven_at_most_that_fast(tmp_path):
    path = write_mission(tmp_path, "edge_rules: [{edge: [D, G], both: true, "
                                   "speed_limit_mm_s: 100}]\n")
    trace = tmp_path / "t.jsonl"
    summary, _ = run_mission(load_mission(path), RunOptions(trace=str(trace)))
    assert summary.status == "SUCCESS" and summary.route == list("ADG")
    recs = [json.loads(line) for line in trace.read_text().splitlines()]
    on = {"AD": [], "DG": []}
    for a, b in zip(recs, recs[1:]):
        if a["edge"] and a["edge"] == b["edge"]:
            truth = math.dist(a["truth"], b["truth"]) / (b["t"] - a["t"])
            on["".join(a["edge"])].append((math.hypot(*a["setpoint"][:2]), truth))
    # the set-point (lateral correction included; the trace rounds to 0.01 mm/s) and the
    # ground truth (the simulated wheels' scale error is a few per cent) on D→G
    assert max(sp for sp, _ in on["DG"]) <= 100.01
    assert max(v for _, v in on["DG"]) <= 103.0
    assert max(sp for sp, _ in on["AD"]) > 190.0          # A→D has no limit
