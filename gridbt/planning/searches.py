"""Planners by name: greedy, dijkstra, bfs, dfs, astar and the turn-aware `fastest`.

Every planner honours the grid's edge rules: closed edges are never planned, penalties
and class costs are part of `grid.weight`, and `fastest` drives each edge at its speed
limit when that is below the cruise speed. They also honour the blocked edges of the
grid view they are given (they read `grid.csr()` / the unblocked adjacency of
`grid.with_blocked(edges)`); the blocked edges belong to the run, so re-planning from
the robot's current node and heading is just another call of `plan_from` with them.

The optimal planners also report ties: every other route of the same optimal cost. They
are found by walking back from the goal over "tight" in-edges (dist[u] + w == dist[v])
of the planner's own distance labels, so they cost little beyond the search itself; at
most MAX_TIES are listed (`ties_truncated` says when more exist).

Among routes of equal cost every planner takes the one with the fewest turns (quarter
turns, a U-turn counts two, including the turn from the start heading and the final turn
to the goal heading), then the first in the order ties are listed: on an open grid a
staircase and an L-shaped route cost the same, but on a robot every turn costs seconds.
The choice is a small dynamic programme over the same tight edges, run only when a tie
exists.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from gridbt.planning.graph import (
    INF,
    PlanResult,
    _csr_rows,
    _fail,
    _heading_of,
    _heuristic,
    _heuristic_np,
    _lists,
    _quarters,
    _ratio,
    _route_cost,
    _tol,
    _unreachable,
    _walk_back,
)
from gridbt.planning.ties import _finish
from gridbt.world.grid import Grid

#: Depth-first branch and bound stops (and fails) after this many node expansions.
DFS_MAX_EXPANSIONS = 2_000_000


# ----- greedy ---------------------------------------------------------------------------
def failure_name(result: PlanResult) -> str:
    """The mission's reason for a failed plan: `dead end at NODE` when greedy walked into
    one (there may well be a route: greedy does not look back), else `no route`."""
    why = result.reason or ""
    return why.split(":", 1)[0] if why.startswith("dead end at ") else "no route"


def greedy(grid: Grid, start: str, goal: str, *, start_heading: float | None = None,
           **_: Any) -> PlanResult:
    """From each node take the cheapest unblocked edge to an unvisited node; a dead end fails.

    Between edges of equal weight it keeps the heading (fewest quarter turns), then takes
    the lowest node index.
    """
    s, t = grid.node_index(start), grid.node_index(goal)
    if s == t:
        return PlanResult(True, [], 0.0, 0, planner="greedy")
    indptr, indices, data = _lists(grid)
    heading = _heading_of(grid)
    route, visited, cost = [s], {s}, 0.0
    hin = start_heading
    while route[-1] != t:
        u = route[-1]
        best: tuple[float, float, int] | None = None  # (weight, quarter turns, node)
        for j in range(indptr[u], indptr[u + 1]):
            v, w = indices[j], data[j]
            if v in visited:
                continue
            q = _quarters(hin, heading(u, v))
            if best is None or w < best[0] - _tol(w) or (abs(w - best[0]) <= _tol(w)
                                                        and q < best[1] - 1e-9):
                best = (w, q, v)
        if best is None:
            names = " ".join(grid.names[i] for i in route)
            return _fail("greedy", f"dead end at {grid.names[u]}: no unblocked edge to an "
                         f"unvisited node (route so far {names})", len(route))
        weight, _turns, v = best
        hin = heading(u, v)
        route.append(v)
        visited.add(v)
        cost += weight
    return PlanResult(True, [grid.names[i] for i in route], cost, len(route) - 1, [], None,
                      "greedy")


# ----- dijkstra -------------------------------------------------------------------------
def dijkstra(grid: Grid, start: str, goal: str, *, ties: bool = True,
            start_heading: float | None = None, goal_heading: float | None = None,
            **_: Any) -> PlanResult:
    """Cheapest route via scipy.sparse.csgraph.dijkstra (C speed); expanded = nodes settled."""
    from scipy.sparse.csgraph import dijkstra as sp_dijkstra

    s, t = grid.node_index(start), grid.node_index(goal)
    if s == t:
        return PlanResult(True, [], 0.0, 0, planner="dijkstra")
    dist, pred = sp_dijkstra(grid.csr(), directed=True, indices=s, return_predecessors=True)
    expanded = int(np.isfinite(dist).sum())
    if not np.isfinite(dist[t]):
        return _unreachable(grid, "dijkstra", s, t, expanded)
    return _finish(grid, "dijkstra", s, t, _walk_back(pred, s, t), float(dist[t]), expanded,
                   lambda v: float(dist[v]), ties, start_heading, goal_heading, dist)


# ----- bfs ------------------------------------------------------------------------------
def bfs(grid: Grid, start: str, goal: str, *, ties: bool = True,
       start_heading: float | None = None, goal_heading: float | None = None,
       **_: Any) -> PlanResult:
    """Level by level from the start, keeping the cheapest arrival per node until none improves."""
    s, t = grid.node_index(start), grid.node_index(goal)
    if s == t:
        return PlanResult(True, [], 0.0, 0, planner="bfs")
    indptr, indices, data = _lists(grid)
    dist = {s: 0.0}
    parent: dict[int, int] = {}
    frontier, expanded = [s], 0
    while frontier:
        nxt: list[int] = []
        queued: set[int] = set()
        for u in frontier:
            expanded += 1
            du = dist[u]
            for j in range(indptr[u], indptr[u + 1]):
                v, g = indices[j], du + data[j]
                if g < dist.get(v, INF):
                    dist[v] = g
                    parent[v] = u
                    if v not in queued:
                        queued.add(v)
                        nxt.append(v)
        frontier = nxt
    if t not in dist:
        return _unreachable(grid, "bfs", s, t, expanded)
    return _finish(grid, "bfs", s, t, _walk_back(parent, s, t), dist[t], expanded,
                   lambda v: dist.get(v, INF), ties, start_heading, goal_heading)


# ----- dfs ------------------------------------------------------------------------------
def dfs(grid: Grid, start: str, goal: str, *, ties: bool = True,
       start_heading: float | None = None, goal_heading: float | None = None,
       **_: Any) -> PlanResult:
    """Depth first, cheapest edge first, pruning by best arrival and by bound + admissible h.

    Optimal when it finishes; exponential in the worst case, so it gives up (a failure with
    a reason) after DFS_MAX_EXPANSIONS expansions: a 30×30 random grid takes ~0.4 M.
    """
    s, t = grid.node_index(start), grid.node_index(goal)
    if s == t:
        return PlanResult(True, [], 0.0, 0, planner="dfs")
    indptr, indices, data = _lists(grid)
    h = _heuristic(grid, t)
    order: dict[int, list[int]] = {}
    best = {s: 0.0}
    bound, best_route, expanded = INF, None, 1
    path, gs, its = [s], [0.0], [0]
    while path:
        u, i = path[-1], its[-1]
        slots = order.get(u)
        if slots is None:
            slots = order[u] = sorted(range(indptr[u], indptr[u + 1]),
                                      key=lambda j: (data[j], indices[j]))
        if u == t or i >= len(slots):
            path.pop()
            gs.pop()
            its.pop()
            continue
        its[-1] = i + 1
        j = slots[i]
        v, g = indices[j], gs[-1] + data[j]
        if g >= best.get(v, INF) or g + h[v] > bound + _tol(bound):
            continue
        best[v] = g
        expanded += 1
        if expanded > DFS_MAX_EXPANSIONS:
            found = f"best cost so far {bound:g}" if best_route else "no route found yet"
            return _fail("dfs", f"dfs gave up after {DFS_MAX_EXPANSIONS:,} expansions ({found}); "
                         f"branch and bound is exponential on big grids, use dijkstra or astar",
                         expanded)
        if v == t:
            if g < bound:
                bound, best_route = g, path + [v]
            continue
        path.append(v)
        gs.append(g)
        its.append(0)
    if best_route is None:
        return _unreachable(grid, "dfs", s, t, expanded)
    return _finish(grid, "dfs", s, t, best_route, bound, expanded,
                   lambda v: best.get(v, INF), ties, start_heading, goal_heading)


# ----- astar ----------------------------------------------------------------------------
def astar(grid: Grid, start: str, goal: str, *, ties: bool = True,
         start_heading: float | None = None, goal_heading: float | None = None,
         **_: Any) -> PlanResult:
    """A* with h = straight-line distance × the grid's smallest weight/mm (consistent).

    A heapq best-first search first (cheap when few nodes need expanding); past its budget
    the search is redone in scipy's C code as Dijkstra on the reduced costs
    w - h(u) + h(v) ≥ 0, which settles nodes in the same f = g + h order.
    """
    s, t = grid.node_index(start), grid.node_index(goal)
    if s == t:
        return PlanResult(True, [], 0.0, 0, planner="astar")
    budget = min(ASTAR_HEAP_BUDGET_MAX, len(grid) // ASTAR_HEAP_BUDGET_DIV)
    out = _astar_heap(grid, s, t, ties, budget) if budget >= ASTAR_HEAP_BUDGET_MIN else None
    if out is None:
        out = _astar_reduced(grid, s, t, ties)
    route, cost, expanded, label = out
    if route is None:
        return _unreachable(grid, "astar", s, t, expanded)
    return _finish(grid, "astar", s, t, route, cost, expanded, label, ties, start_heading,
                   goal_heading)


#: The heapq A* hands over to the scipy one after min(MAX, nodes // DIV) expansions, and is
#: skipped when that budget is below MIN: small searches on big grids stay O(expanded), the
#: rest get C speed (break-even measured with bench/planners.py).
ASTAR_HEAP_BUDGET_MAX = 5000
ASTAR_HEAP_BUDGET_DIV = 100
ASTAR_HEAP_BUDGET_MIN = 1000

_AStarOut = tuple[list[int] | None, float, int, Callable[[int], float]]


def _astar_heap(grid: Grid, s: int, t: int, ties: bool, budget: int) -> _AStarOut | None:
    """Textbook A* with labels in dicts, reading CSR rows as needed; None when over `budget`.

    Nothing here is O(nodes), so a short search on a huge grid stays short.
    """
    m = grid.csr()
    indptr, indices, data = m.indptr, m.indices, m.data
    xs, ys = grid.xy[:, 0], grid.xy[:, 1]
    r, xt, yt, hypot = _ratio(grid), float(xs[t]), float(ys[t]), math.hypot
    hs: dict[int, float] = {}
    g = {s: 0.0}
    parent: dict[int, int] = {}
    closed: set[int] = set()
    heap = [(hypot(float(xs[s]) - xt, float(ys[s]) - yt) * r, s)]
    push, pop = heapq.heappush, heapq.heappop
    found, limit = INF, INF
    while heap:
        f, u = pop(heap)
        if f > limit:
            break
        if u in closed:
            continue
        closed.add(u)
        if len(closed) > budget:
            return None
        gu = g[u]
        if u == t:
            found, limit = gu, gu + _tol(gu)
            if not ties:
                break
            continue
        a, b = indptr[u], indptr[u + 1]
        for v, w in zip(indices[a:b].tolist(), data[a:b].tolist(), strict=True):
            gv = gu + w
            if gv < g.get(v, INF):
                g[v] = gv
                parent[v] = u
                hv = hs.get(v)
                if hv is None:
                    hv = hs[v] = hypot(float(xs[v]) - xt, float(ys[v]) - yt) * r
                push(heap, (gv + hv, v))
    if t not in closed:
        return None, INF, len(closed), lambda v: g.get(v, INF)
    return _walk_back(parent, s, t), found, len(closed), lambda v: g.get(v, INF)


def _astar_reduced(grid: Grid, s: int, t: int, ties: bool) -> _AStarOut:
    """A* as scipy Dijkstra on w - h(u) + h(v) ≥ 0 with a limit growing 4× per round."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra as sp_dijkstra

    fwd = grid.csr()
    rows = _csr_rows(grid)
    cached = grid._cache.get("planning.reduced")
    if cached is not None and cached[0] == t:
        h, red = cached[1], cached[2]
    else:  # kept for the last goal: re-plans towards the same goal reuse it until a block
        h = _heuristic_np(grid, t)
        red = csr_matrix((np.maximum(fwd.data - h[rows] + h[fwd.indices], 0.0), fwd.indices,
                          fwd.indptr), shape=fwd.shape, copy=False)
        grid._cache["planning.reduced"] = (t, h, red)
    limit = max(float(h[s]), float(red.data.mean()) if red.nnz else 0.0) / 16.0 or 1.0
    settled_before = -1
    while True:
        d, pred = sp_dijkstra(red, directed=True, indices=s, limit=limit,
                              return_predecessors=True)
        settled = np.isfinite(d)
        if settled[t]:
            break
        count = int(settled.sum())
        if count == settled_before:
            out = settled[rows] & ~settled[fwd.indices]
            if not out.any():
                return None, INF, count, lambda v: INF
            limit = max(limit, float((d[rows[out]] + red.data[out]).min()))
        settled_before = count
        limit *= 4.0
    dt = float(d[t])
    if ties and limit < dt + _tol(dt):
        d, pred = sp_dijkstra(red, directed=True, indices=s, limit=dt + 2 * _tol(dt),
                              return_predecessors=True)
    route = _walk_back(pred, s, t)
    g = d + h[s] - h
    return (route, _route_cost(grid, route), int((d <= dt + _tol(dt)).sum()),
            lambda v: float(g[v]))
