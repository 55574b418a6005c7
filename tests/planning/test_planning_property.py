"""Property tests: on random directed grids every optimal planner agrees with networkx.

Costs must equal networkx's shortest path length, and route + ties must be exactly the set
of simple paths of that cost (enumerated with networkx.all_simple_paths). The turn-aware
planner is checked against networkx on an independently built (node, heading) graph.
"""

import math

import networkx as nx
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gridbt.control.config import ControlConfig
from gridbt.planning import graph, searches, ties
from gridbt.planning.graph import MAX_TIES
from gridbt.planning.registry import PLANNERS, plan_from
from gridbt.world.grid import Grid
from gridbt.world.motions import route_motions
from tests.conftest import examples

OPTIMAL = ("dijkstra", "bfs", "dfs", "astar")
HEADINGS = (0.0, 90.0, 180.0, 270.0)


@st.composite
def grids(draw):
    """A small lattice with a random subset of directed neighbour edges, small integer weights."""
    rows, cols = draw(st.integers(2, 3)), draw(st.integers(2, 4))
    base = Grid.from_layout(rows, cols, spacing_mm=draw(st.sampled_from([500.0, 1000.0])))
    keep = np.array(draw(st.lists(st.booleans(), min_size=len(base.src),
                                  max_size=len(base.src))))
    if not keep.any():
        keep[0] = True
    weights = draw(st.lists(st.integers(1, 3), min_size=int(keep.sum()),
                            max_size=int(keep.sum())))
    grid = Grid("rand", base.names, base.xy, base.src[keep], base.dst[keep],
                np.array(weights, dtype=float))
    n = len(grid)
    s = draw(st.integers(0, n - 1))
    t = draw(st.integers(0, n - 1).filter(lambda x: x != s))
    blocked = [(grid.names[grid.src[e]], grid.names[grid.dst[e]])
               for e in draw(st.lists(st.integers(0, len(grid.src) - 1), max_size=3))]
    return grid.with_blocked(blocked), grid.names[s], grid.names[t]


def to_nx(grid: Grid) -> nx.DiGraph:
    g = nx.DiGraph()
    g.add_nodes_from(grid.names)
    for e in grid.edges():
        if not grid.is_blocked(e.src, e.dst):
            g.add_edge(e.src, e.dst, weight=e.weight, length=e.length_mm)
    return g


def path_cost(g: nx.DiGraph, path: list[str], key: str = "weight") -> float:
    return sum(g[a][b][key] for a, b in zip(path[:-1], path[1:], strict=True))


@settings(max_examples=examples(300), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grids())
def test_optimal_planners_match_networkx_with_exact_ties(case):
    grid, s, t = case
    g = to_nx(grid)
    reachable = nx.has_path(g, s, t)
    if reachable:
        best = nx.dijkstra_path_length(g, s, t)
        optimal = {tuple(p) for p in nx.all_simple_paths(g, s, t)
                   if math.isclose(path_cost(g, p), best)}
    for name in OPTIMAL:
        r = plan_from(grid, name, s, 90.0, t)
        assert r.ok == reachable, name
        if not reachable:
            assert r.reason and r.route == []
            continue
        assert math.isclose(r.cost, best), name
        assert math.isclose(path_cost(g, r.route), best), name
        every = [tuple(r.route)] + [tuple(x) for x in r.ties]
        assert len(every) == len(set(every)), name
        assert set(every) == optimal, name
        assert r.ties == sorted(r.ties)


def direction(grid: Grid, a: str, b: str) -> float:
    """Heading of the edge a→b, degrees CCW from east."""
    (xa, ya), (xb, yb) = grid.position(a), grid.position(b)
    return math.degrees(math.atan2(yb - ya, xb - xa)) % 360.0


def quarter_turns(a: float, b: float) -> int:
    """Quarter turns from heading a to heading b (a U-turn counts two)."""
    return round(abs((b - a + 180.0) % 360.0 - 180.0) / 90.0)


@settings(max_examples=examples(200), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grids(), st.sampled_from(HEADINGS))
def test_greedy_matches_a_reference_walk(case, h0):
    grid, s, t = case
    r = plan_from(grid, "greedy", s, h0, t)
    g = to_nx(grid)
    route, heading = [s], h0
    while route[-1] != t:
        u = route[-1]
        options = [(d["weight"], quarter_turns(heading, direction(grid, u, v)), grid.index[v], v)
                   for v, d in g[u].items() if v not in route]
        if not options:
            break
        v = min(options)[3]
        heading = direction(grid, u, v)
        route.append(v)
    assert r.ok == (route[-1] == t)
    if r.ok:
        assert r.route == route
        assert math.isclose(path_cost(g, r.route), r.cost)
    else:
        assert f"dead end at {route[-1]}" in r.reason


@settings(max_examples=examples(200), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grids(), st.booleans())
def test_astar_heap_and_reduced_cost_searches_agree(case, heap):
    grid, s, t = case
    names = ("ASTAR_HEAP_BUDGET_MAX", "ASTAR_HEAP_BUDGET_DIV", "ASTAR_HEAP_BUDGET_MIN")
    saved = [getattr(searches, k) for k in names]
    for k, v in zip(names, (10**9, 1, 0) if heap else (0, 1, 1), strict=True):
        setattr(searches, k, v)
    try:
        r = plan_from(grid, "astar", s, 90.0, t)
    finally:
        for k, v in zip(names, saved, strict=True):
            setattr(searches, k, v)
    d = plan_from(grid, "dijkstra", s, 90.0, t)
    assert r.ok == d.ok
    if r.ok:
        assert math.isclose(r.cost, d.cost) and 0 < r.expanded <= len(grid)
        assert sorted([r.route] + r.ties) == sorted([d.route] + d.ties)


def state_graph(g: nx.DiGraph, grid: Grid, speed: float, turn_speed: float) -> nx.DiGraph:
    """(node, heading) graph built straight from the definition: drive, or turn 90°."""
    sg = nx.DiGraph()
    tq = 90.0 / turn_speed
    for n in g.nodes:
        for k in range(4):
            sg.add_edge((n, k), (n, (k + 1) % 4), weight=tq)
            sg.add_edge((n, k), (n, (k - 1) % 4), weight=tq)
    for a, b, data in g.edges(data=True):
        (xa, ya), (xb, yb) = grid.position(a), grid.position(b)
        k = int(round(math.degrees(math.atan2(yb - ya, xb - xa)) / 90.0)) % 4
        sg.add_edge((a, k), (b, k), weight=data["length"] / speed)
    return sg


@settings(max_examples=examples(200), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grids(), st.sampled_from(HEADINGS), st.sampled_from((None,) + HEADINGS),
       st.sampled_from([100.0, 200.0, 500.0]), st.sampled_from([45.0, 90.0, 180.0]))
def test_fastest_matches_networkx_state_graph(case, h0, hg, speed, turn):
    grid, s, t = case
    ctl = ControlConfig(speed_mm_s=speed, turn_speed_deg_s=turn)
    g = to_nx(grid)
    sg = state_graph(g, grid, speed, turn)
    dist = nx.single_source_dijkstra_path_length(sg, (s, int(h0 // 90)))
    kg = None if hg is None else int(hg // 90)
    tq = 90.0 / turn

    def final(k):
        return 0.0 if kg is None else min((kg - k) % 4, (k - kg) % 4) * tq

    best = min((dist[(t, k)] + final(k) for k in range(4) if (t, k) in dist), default=math.inf)
    r = plan_from(grid, "fastest", s, h0, t, hg, ctl)
    assert r.ok == math.isfinite(best)
    if not r.ok:
        return
    assert math.isclose(r.cost, best)

    def route_time(p):
        m = route_motions(grid, list(p), h0, hg)
        return path_cost(g, list(p), "length") / speed + m.turn_quarters() * tq

    assert math.isclose(route_time(r.route), best)
    optimal = {tuple(p) for p in nx.all_simple_paths(g, s, t) if math.isclose(route_time(p), best)}
    every = [tuple(r.route)] + [tuple(x) for x in r.ties]
    assert len(every) == len(set(every))
    assert set(every) == optimal


def turns_along(grid: Grid, route: tuple[str, ...], h0: float, hg: float | None) -> int:
    """Quarter turns a robot makes along a route: from h0, at every corner, to hg at the end."""
    heading, total = h0, 0
    for a, b in zip(route[:-1], route[1:], strict=True):
        d = direction(grid, a, b)
        total += quarter_turns(heading, d)
        heading = d
    return total + (0 if hg is None else quarter_turns(heading, hg))


@settings(max_examples=examples(300), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grids(), st.sampled_from(HEADINGS), st.sampled_from((None,) + HEADINGS))
def test_ties_break_by_fewest_turns_then_listing_order(case, h0, hg):
    grid, s, t = case
    g = to_nx(grid)
    if not nx.has_path(g, s, t):
        return
    for name in OPTIMAL + ("fastest",):
        r = plan_from(grid, name, s, h0, t, hg)
        every = [tuple(r.route)] + [tuple(x) for x in r.ties]
        fewest = min(turns_along(grid, p, h0, hg) for p in every)
        order = [tuple(grid.index[n] for n in p) for p in every if
                 turns_along(grid, p, h0, hg) == fewest]
        assert turns_along(grid, tuple(r.route), h0, hg) == fewest, name
        assert tuple(grid.index[n] for n in r.route) == min(order), name
        quick = plan_from(grid, name, s, h0, t, hg, ties=False)
        assert quick.route == r.route and quick.ties == [], name


def _three_tie_breaks(grid: Grid, s: int, t: int, h0, hg, budget: int = 20_000):
    """The per-node walk, the state search and the level sweep on Dijkstra's labels."""
    from scipy.sparse.csgraph import dijkstra

    dist = dijkstra(grid.csr(), directed=True, indices=s)
    label = lambda v: float(dist[v])  # noqa: E731
    preds = graph._csr_preds(grid.csr(reverse=True))
    return (ties._fewest_turns(grid, s, t, label, preds, h0, hg),
            ties._fewest_turns_search(grid, s, t, label, preds, h0, hg, budget),
            ties._fewest_turns_levels(grid, s, t, dist, h0, hg))


@settings(max_examples=examples(300), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grids(), st.sampled_from((None,) + HEADINGS), st.sampled_from((None, 45.0) + HEADINGS))
def test_the_three_tie_breaks_agree(case, h0, hg):
    grid, s, t = case
    si, ti = grid.index[s], grid.index[t]
    walk, search, levels = _three_tie_breaks(grid, si, ti, h0, hg)
    if walk is None:
        return
    assert search in (None, walk) and levels in (None, walk)
    assert search is not None  # compass grids and headings: the search always applies


def test_when_the_search_gives_up_the_level_sweep_gives_the_same_route():
    # facing S in the SW corner, the NE goal faced E: every column is a route of 3 turns
    grid = Grid.from_layout(40, 40)
    s, t = grid.index["r0c0"], grid.index["r39c39"]
    walk, search, levels = _three_tie_breaks(grid, s, t, 270.0, 0.0, budget=50)
    assert search is None and levels == walk and walk is not None
    assert plan_from(grid, "dijkstra", "r0c0", 270.0, "r39c39", 0.0).route == \
        grid.names_of(walk)


def test_open_grid_corner_to_corner_takes_one_turn():
    grid = Grid.from_layout(10, 10, name="open10")
    for name in PLANNERS:
        for h0 in HEADINGS:
            r = plan_from(grid, name, "r0c0", h0, "r9c9")
            assert r.ok and len(r.route) == 19, name
            motions = route_motions(grid, r.route, h0).motions
            corners = turns_along(grid, tuple(r.route), h0, None) - turns_along(
                grid, tuple(r.route[:2]), h0, None)
            assert corners <= 1, (name, h0, motions)
            if name not in ("greedy", "fastest"):
                assert len(r.ties) == MAX_TIES and r.ties_truncated


def test_every_planner_is_registered():
    assert set(PLANNERS) == {"greedy", "dijkstra", "bfs", "dfs", "astar", "fastest"}
