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
import weakref
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from gridbt.config.schema import describe
from gridbt.control.config import ControlConfig
from gridbt.errors import ConfigError, InputError
from gridbt.world.grid import Grid
from gridbt.world.motions import AXIS_TOL_DEG, compass_index, diagonal_error, edge_compass

#: At most this many tie routes are reported per plan.
MAX_TIES = 100
#: Relative tolerance for "equal cost" (float sums along different routes).
REL_EPS = 1e-9
INF = math.inf
#: Depth-first branch and bound stops (and fails) after this many node expansions.
DFS_MAX_EXPANSIONS = 2_000_000


@dataclass
class PlanResult:
    """Outcome of one planning call; `route` is [] when start == goal or on failure.

    `cost` is in weight units (seconds for `fastest`; inf on failure). `expanded` counts
    the nodes a planner expanded (states for `fastest`; every settled node for the scipy
    based ones). `ties` are the other routes of the same optimal cost, sorted.
    """

    ok: bool
    route: list[str]
    cost: float
    expanded: int
    ties: list[list[str]] = field(default_factory=list)
    reason: str | None = None
    planner: str = ""
    ties_truncated: bool = False


# ----- shared helpers -------------------------------------------------------------------
def _lists(grid: Grid) -> tuple[list[int], list[int], list[float]]:
    """Unblocked out-edges as Python lists (CSR indptr, neighbour, weight), cached on the grid."""
    key = "planning.lists"
    if key not in grid._cache:
        m = grid.csr()
        grid._cache[key] = (m.indptr.tolist(), m.indices.tolist(), m.data.tolist())
    return grid._cache[key]


def _tol(cost: float) -> float:
    return REL_EPS * max(1.0, abs(cost))


def _fail(planner: str, reason: str, expanded: int) -> PlanResult:
    return PlanResult(False, [], INF, expanded, [], reason, planner)


def _unreachable(grid: Grid, planner: str, s: int, t: int, expanded: int) -> PlanResult:
    closed = len(grid.closed)
    blocked = int((~grid.active_mask()).sum()) - closed  # edges that exist and are blocked
    parts = [f"{n} {what} edge{'s' * (n != 1)}" for n, what in ((blocked, "blocked"),
                                                                (closed, "closed")) if n]
    extra = f" with {' and '.join(parts)}" if parts else ""
    return _fail(planner, f"{grid.names[t]} cannot be reached from {grid.names[s]}{extra}",
                 expanded)


def _walk_back(parent: dict[int, int] | np.ndarray, s: int, t: int) -> list[int]:
    route = [t]
    while route[-1] != s:
        route.append(int(parent[route[-1]]))
    route.reverse()
    return route


def _tie_paths(
    targets: list[int],
    source: int,
    dist: Callable[[int], float],
    preds: Callable[[int], list[tuple[int, float]]],
    node_of: Callable[[int], int] | None,
    limit: int,
) -> tuple[list[tuple[int, ...]], bool]:
    """Distinct node routes of every optimal path, walking tight in-edges back from `targets`.

    A predecessor u of v is tight when dist(u) + w == dist(v) (relative REL_EPS). Labels
    must be real path costs and exact on optimal routes; then every walk ends at `source`.
    `node_of` maps a search state to its node (None: the states are the nodes). Returns at
    most `limit` routes and whether more exist.
    """
    found: list[tuple[int, ...]] = []
    seen: set[tuple[int, ...]] = set()
    memo: dict[int, tuple[int, ...]] = {}

    def tight(v: int, depth: int) -> Iterator[int]:
        opts = memo.get(v)
        if opts is None:
            dv = dist(v)
            tol = _tol(dv)
            opts = memo[v] = tuple(sorted(u for u, w in preds(v)
                                          if abs(dist(u) + w - dv) <= tol))
        if len(opts) > 1:
            # the first choice turns with the depth, so the first walk zigzags: its tight
            # alternatives lie a few steps from the source, not hundreds (on a lattice, a
            # walk down one column and along one row branches only where it turned)
            k = depth % len(opts)
            opts = opts[k:] + opts[:k]
        return iter(opts)

    for target in targets:
        path, options = [target], [tight(target, 0)]
        while path:
            if path[-1] == source:
                if node_of is None:
                    key = tuple(reversed(path))
                else:
                    nodes: list[int] = []
                    for st in reversed(path):
                        n = node_of(st)
                        if not nodes or nodes[-1] != n:
                            nodes.append(n)
                    key = tuple(nodes)
                if key not in seen:
                    if len(found) >= limit:
                        return found, True
                    seen.add(key)
                    found.append(key)
                path.pop()
                options.pop()
                continue
            u = next(options[-1], None)
            if u is None:
                path.pop()
                options.pop()
                continue
            path.append(u)
            options.append(iter(()) if u == source else tight(u, len(path)))
    return found, False


def _csr_preds(rev: Any) -> Callable[[int], list[tuple[int, float]]]:
    """In-edges (source, cost) of a node from a reversed CSR matrix."""
    indptr, indices, data = rev.indptr, rev.indices, rev.data

    def preds(v: int) -> list[tuple[int, float]]:
        a, b = indptr[v], indptr[v + 1]
        return list(zip(indices[a:b].tolist(), data[a:b].tolist(), strict=True))

    return preds


# ----- tie-break: fewest turns among equal-cost routes ------------------------------------
def _heading_of(grid: Grid) -> Callable[[int, int], float]:
    """Heading (deg, CCW from east) of the segment u→v: the compass direction within tolerance."""
    static = _STATIC.setdefault(grid, {})
    if "xy" not in static:
        static["xy"] = grid.xy.tolist()
    xy = static["xy"]

    def heading(u: int, v: int) -> float:
        (xa, ya), (xb, yb) = xy[u], xy[v]
        deg = math.degrees(math.atan2(yb - ya, xb - xa)) % 360.0
        k = round(deg / 90.0)
        return (k % 4) * 90.0 if abs(deg - k * 90.0) <= AXIS_TOL_DEG else deg

    return heading


def _quarters(a_deg: float | None, b_deg: float) -> float:
    """Turn from heading a to heading b in quarter turns (0..2; no turn when a is None)."""
    if a_deg is None:
        return 0.0
    return abs((b_deg - a_deg + 180.0) % 360.0 - 180.0) / 90.0


def _tight_graph(
    targets: list[int],
    dist: Callable[[int], float],
    preds: Callable[[int], list[tuple[int, float]]],
) -> tuple[dict[int, list[int]], dict[int, list[int]]]:
    """The tight in-edges (dist[u] + w == dist[v], relative REL_EPS) that lead back from
    `targets`, as in-lists and out-lists per node (both sorted): exactly the edges of
    optimal routes to the targets."""
    into: dict[int, list[int]] = {}
    stack, queued = list(targets), set(targets)
    while stack:
        v = stack.pop()
        dv = dist(v)
        tol = _tol(dv)
        ins = sorted(u for u, w in preds(v) if abs(dist(u) + w - dv) <= tol)
        into[v] = ins
        fresh = [u for u in ins if u not in queued]
        queued.update(fresh)
        stack.extend(fresh)
    out: dict[int, list[int]] = {v: [] for v in into}
    for v, ins in into.items():
        for u in ins:
            out[u].append(v)
    for v in out:
        out[v].sort()
    return into, out


def _fewest_turns(
    grid: Grid,
    s: int,
    t: int,
    dist: Callable[[int], float],
    preds: Callable[[int], list[tuple[int, float]]],
    start_heading: float | None,
    goal_heading: float | None,
) -> list[int] | None:
    """The optimal route with the fewest quarter turns, lowest node indices first on a tie.

    Works on the tight in-edges (dist[u] + w == dist[v]) that lead back from t: exactly the
    edges of optimal routes. A backward pass gives, per tight edge, the fewest quarter turns
    from arriving over it to the goal; a forward walk then takes, at each node, the lowest
    next node that keeps that minimum. None when the labels do not form such a graph.
    Pure Python, O(nodes on optimal routes): ~30 µs a node, so 0.3 s for an open 100×100
    grid corner to corner; with random weights optimal routes are nearly unique.
    """
    h = _heading_of(grid)
    into, out = _tight_graph([t], dist, preds)
    if s not in into:
        return None
    togo: dict[tuple[int, int], float] = {}
    for v in sorted(into, key=dist, reverse=True):  # the goal side first
        for u in into[v]:
            h_uv = h(u, v)
            if v == t:
                togo[u, v] = 0.0 if goal_heading is None else _quarters(h_uv, goal_heading)
                continue
            nxt = [_quarters(h_uv, h(v, w)) + togo[v, w] for w in out[v] if (v, w) in togo]
            if not nxt:
                return None
            togo[u, v] = min(nxt)
    route: list[int] = [s]
    hin: float | None = start_heading
    while route[-1] != t:
        v = route[-1]
        options = [(_quarters(hin, h(v, w)) + togo[v, w], w) for w in out[v] if (v, w) in togo]
        if not options or len(route) > len(into):
            return None
        least = min(c for c, _ in options)
        w = min(w for c, w in options if c <= least + 1e-9)
        hin = h(v, w)
        route.append(w)
    return route


def _compass_of(deg: float | None) -> int | None:
    """Compass index (0 E, 1 N, 2 W, 3 S) of a heading within AXIS_TOL_DEG, else None."""
    if deg is None:
        return None
    k = round(deg / 90.0)
    return k % 4 if abs(deg - k * 90.0) <= AXIS_TOL_DEG else None


def _turns_bound(dx: float, dy: float, h0: int, a: int, slack: float) -> int:
    """Fewest quarter turns of any compass polyline in the plane that starts facing h0 and
    ends displaced by (dx, dy) facing a: a lower bound for every route on a grid (0 E, 1 N,
    2 W, 3 S). `slack` widens "straight ahead" by the tolerance of compass edges."""
    c, s = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[h0]
    fwd, left = dx * c + dy * s, -dx * s + dy * c
    room = slack * abs(fwd) + 1e-6 * (1.0 + abs(fwd) + abs(left))
    rel = (a - h0) % 4
    if rel == 0:
        if fwd >= -room:
            return 0 if abs(left) <= room else 2
        return 4
    if rel == 2:
        return 2
    side = left if rel == 1 else -left
    return 1 if fwd >= -room and side >= -room else 3


def _fewest_turns_search(
    grid: Grid,
    s: int,
    t: int,
    dist: Callable[[int], float],
    preds: Callable[[int], list[tuple[int, float]]],
    start_heading: float | None,
    goal_heading: float | None,
    budget: int = 20_000,
) -> list[int] | None:
    """`_fewest_turns` by a best-first search over (node, heading) states: the same route,
    touching only the states that can lie on a route with the fewest turns.

    Backwards from the goal over tight in-edges (the edges of optimal routes), a state
    (v, a) — at v facing a — gets A(v, a), the fewest quarter turns still to make (the goal's
    final turn included): driving an edge keeps the heading (0), a quarter turn in place
    costs 1. States are taken in order of A plus a consistent lower bound on the turns from
    the start to them (`_turns_bound`), until that sum passes the best the start can do; a
    state left out cannot lie on a route with the fewest turns. The forward walk then takes,
    at each node, the successor with the fewest turns to go, the lowest index on a tie. An
    open 1000×1000 grid corner to corner takes ~4,000 states instead of a walk over a
    million nodes. None when an edge is not a compass direction, the start heading is not
    one, or the search passes `budget` states (the per-node walk takes over).
    """
    h0 = _compass_of(start_heading)
    if start_heading is not None and h0 is None:
        return None
    xy = grid.xy
    sx, sy = float(xy[s, 0]), float(xy[s, 1])
    axis = math.tan(math.radians(AXIS_TOL_DEG))
    slack = grid.edge_slack()

    def compass(u: int, v: int) -> int | None:
        dx, dy = float(xy[v, 0] - xy[u, 0]), float(xy[v, 1] - xy[u, 1])
        ax, ay = abs(dx), abs(dy)
        if min(ax, ay) > axis * max(ax, ay):
            return None
        return (0 if dx > 0 else 2) if ax >= ay else (1 if dy > 0 else 3)

    def bound(v: int, a: int) -> int:
        dx, dy = float(xy[v, 0]) - sx, float(xy[v, 1]) - sy
        if h0 is not None:
            return _turns_bound(dx, dy, h0, a, slack)
        return min(_turns_bound(dx, dy, h, a, slack) for h in range(4))

    done: dict[tuple[int, int], float] = {}
    best: dict[tuple[int, int], float] = {}
    heap: list[tuple[float, float, int, int]] = []
    for a in range(4):
        g = 0.0 if goal_heading is None else _quarters(a * 90.0, goal_heading)
        best[t, a] = g
        heapq.heappush(heap, (g + bound(t, a), g, t, a))
    opt = INF
    while heap:
        f, g, v, a = heapq.heappop(heap)
        if f > opt + 1e-9:
            break
        if (v, a) in done:
            continue
        done[v, a] = g
        if len(done) > budget:
            return None
        if v == s and (h0 is None or a == h0):
            opt = min(opt, g)
        steps = [(v, (a + 1) % 4, g + 1.0), (v, (a + 3) % 4, g + 1.0)]
        dv = dist(v)
        tol = _tol(dv)
        for u, w in preds(v):
            if abs(dist(u) + w - dv) <= tol:
                d = compass(u, v)
                if d is None:
                    return None
                if d == a:
                    steps.append((u, a, g))
        for u, b, gu in steps:
            if (u, b) not in done and gu < best.get((u, b), INF):
                best[u, b] = gu
                heapq.heappush(heap, (gu + bound(u, b), gu, u, b))
    if opt == INF:
        return None
    # --- forward: the successor with the fewest turns to go, lowest index on a tie ------
    fwd = grid.csr()
    route = [s]
    hin = h0
    while route[-1] != t:
        v = route[-1]
        dv = dist(v)
        lo, hi = int(fwd.indptr[v]), int(fwd.indptr[v + 1])
        choice: tuple[float, int, int] | None = None
        for w, weight in zip(fwd.indices[lo:hi].tolist(), fwd.data[lo:hi].tolist(),
                             strict=True):
            d = compass(v, w)
            if d is None or (w, d) not in done or abs(dv + weight - dist(w)) > _tol(dist(w)):
                continue
            cost = (0.0 if hin is None else float(_QUARTERS[hin][d])) + done[w, d]
            if choice is None or cost < choice[0] - 1e-9 or \
                    (abs(cost - choice[0]) <= 1e-9 and w < choice[1]):
                choice = (cost, w, d)
        if choice is None or len(route) > len(done):
            return None
        hin = choice[2]
        route.append(choice[1])
    return route


#: Quarter turns between compass headings (index 0 E, 1 N, 2 W, 3 S).
_QUARTERS = [[min((b - a) % 4, (a - b) % 4) for b in range(4)] for a in range(4)]


def _gather(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Positions start..start+count-1 of every (start, count), one run after another."""
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    ends = counts.cumsum()
    return np.repeat(starts + counts - ends, counts) + np.arange(total)


#: Column orders of a (k, 4) array of compass values (E, N, W, S) turned by ±90° and 180°.
_LEFT, _RIGHT, _BACK = np.array([3, 0, 1, 2]), np.array([1, 2, 3, 0]), np.array([2, 3, 0, 1])


def _fewest_turns_levels(
    grid: Grid,
    s: int,
    t: int,
    dist: np.ndarray,
    start_heading: float | None,
    goal_heading: float | None,
) -> list[int] | None:
    """`_fewest_turns` with numpy, for full distance labels (scipy's Dijkstra): the same route,
    in bounded time when very many routes have the fewest turns (the search gives up).

    Taking the nodes in falling order of their distance, one distance level at a time (a
    level's nodes cannot lead to each other over tight edges), gives per node v and arrival
    heading a the fewest quarter turns A[v, a] from there to the goal, final turn included:
    a handful of array operations per level (an open 1000×1000 grid has 2,000 levels, about
    half a second). The forward walk then takes, at each node, the successor with the fewest
    turns to go, the lowest index on a tie. None (the per-node walk takes over) when an edge
    on the way is not a compass direction or the levels are nearly as many as the nodes.
    """
    with np.errstate(invalid="ignore"):  # inf - inf beside unreached nodes: not tight
        return _levels(grid, s, t, dist, start_heading, goal_heading)


def _levels(grid: Grid, s: int, t: int, dist: np.ndarray, start_heading: float | None,
            goal_heading: float | None) -> list[int] | None:
    fwd = grid.csr()
    indptr, indices, data = fwd.indptr, fwd.indices, fwd.data
    top = float(dist[t])
    tol = REL_EPS * max(1.0, abs(top))
    xs, ys = grid.xy[:, 0], grid.xy[:, 1]
    axis = math.tan(math.radians(AXIS_TOL_DEG))
    cand = np.flatnonzero(dist <= top + tol)
    cand = cand[np.argsort(-dist[cand], kind="stable")]
    cuts = np.flatnonzero(np.diff(dist[cand]) < -tol) + 1
    if len(cuts) > len(cand) // 2:
        return None
    n = len(dist)
    in_dag = np.zeros(n, dtype=bool)
    A = np.full((n, 4), np.inf, dtype=np.float32)  # fewest turns to go, per arrival heading
    in_dag[t] = True
    A[t] = [0.0] * 4 if goal_heading is None else \
        [_quarters(a * 90.0, goal_heading) for a in range(4)]
    for level in np.split(cand, cuts):
        level = level[level != t]
        if len(level) == 0:
            continue
        counts = indptr[level + 1] - indptr[level]
        pos = _gather(indptr[level], counts)
        local = np.repeat(np.arange(len(level)), counts)
        w = indices[pos]
        x = level[local]
        keep = in_dag[w]
        keep &= np.abs(dist[x] + data[pos] - dist[w]) <= tol
        if not keep.any():
            continue
        w, x, local = w[keep], x[keep], local[keep]
        dx, dy = xs[w] - xs[x], ys[w] - ys[x]
        ax, ay = np.abs(dx), np.abs(dy)
        if not np.all(np.minimum(ax, ay) <= axis * np.maximum(ax, ay)):
            return None
        d = np.where(ax >= ay, np.where(dx > 0, 0, 2), np.where(dy > 0, 1, 3))
        b = np.full((len(level), 4), np.inf, dtype=np.float32)  # per departure heading
        np.minimum.at(b, (local, d), A[w, d])
        has = np.isfinite(b).any(axis=1)
        b = b[has]
        on = level[has]
        in_dag[on] = True
        A[on] = np.minimum(np.minimum(b, b[:, _BACK] + 2.0),
                           np.minimum(b[:, _LEFT], b[:, _RIGHT]) + 1.0)
    if not in_dag[s]:
        return None
    route = [s]
    hin = start_heading
    limit = int(in_dag.sum())
    while route[-1] != t:
        here = route[-1]
        lo, hi = int(indptr[here]), int(indptr[here + 1])
        w = indices[lo:hi]
        ok = in_dag[w] & (np.abs(dist[here] + data[lo:hi] - dist[w]) <= tol)
        best: tuple[float, int, int] | None = None
        hx, hy = float(xs[here]), float(ys[here])
        for node in w[ok].tolist():
            dx, dy = float(xs[node]) - hx, float(ys[node]) - hy
            k = (0 if dx > 0 else 2) if abs(dx) >= abs(dy) else (1 if dy > 0 else 3)
            option = (_quarters(hin, k * 90.0) + float(A[node, k]), node, k)
            if best is None or option[0] < best[0] - 1e-6 or \
                    (abs(option[0] - best[0]) <= 1e-6 and node < best[1]):
                best = option
        if best is None or len(route) > limit:
            return None
        hin = best[2] * 90.0
        route.append(best[1])
    return route


def _has_ties(grid: Grid, route: list[int], dist: Callable[[int], float],
              dist_array: np.ndarray | None) -> bool:
    """Whether another route of the same cost exists: some node of `route` has two tight
    in-edges (if none has, walking tight in-edges back from the goal only finds `route`)."""
    rev = grid.csr(reverse=True)
    nodes = np.asarray(route[1:], dtype=np.int64)
    lo, hi = rev.indptr[nodes], rev.indptr[nodes + 1]
    counts = hi - lo
    owner = np.repeat(nodes, counts)
    idx = np.repeat(hi - counts.cumsum(), counts) + np.arange(int(counts.sum()))
    src, w = rev.indices[idx], rev.data[idx]
    if dist_array is not None:
        du, dv = dist_array[src], dist_array[owner]
    else:
        du = np.array([dist(int(u)) for u in src])
        dv = np.array([dist(int(v)) for v in owner])
    tight = np.abs(du + w - dv) <= REL_EPS * np.maximum(1.0, np.abs(dv))
    group = np.repeat(np.arange(len(nodes)), counts)
    return bool(np.any(np.bincount(group[tight], minlength=len(nodes)) > 1))


def _finish(
    grid: Grid,
    planner: str,
    s: int,
    t: int,
    route_idx: list[int],
    cost: float,
    expanded: int,
    dist: Callable[[int], float],
    with_ties: bool,
    start_heading: float | None = None,
    goal_heading: float | None = None,
    dist_array: np.ndarray | None = None,
) -> PlanResult:
    """Assemble a successful optimal result: fewest turns among ties, ties from the labels."""
    preds = _csr_preds(grid.csr(reverse=True))
    if with_ties:
        paths, truncated = _tie_paths([t], s, dist, preds, None, MAX_TIES + 2)
        tied = len(paths) > 1
    else:
        paths, truncated = [], False
        tied = _has_ties(grid, route_idx, dist, dist_array)
    if tied:
        # the cheapest of three exact ways that applies: a search over the states that can
        # matter, whole distance levels at a time, or node by node
        better = _fewest_turns_search(grid, s, t, dist, preds, start_heading, goal_heading)
        if better is None and dist_array is not None:
            better = _fewest_turns_levels(grid, s, t, dist_array, start_heading, goal_heading)
        if better is None:
            better = _fewest_turns(grid, s, t, dist, preds, start_heading, goal_heading)
        if better is not None:
            route_idx = better
    ties: list[list[str]] = []
    if with_ties:
        own = tuple(route_idx)
        others = sorted(p for p in paths if p != own)
        truncated = truncated or len(others) > MAX_TIES
        ties = [grid.names_of(p) for p in others[:MAX_TIES]]
    else:
        truncated = False
    return PlanResult(True, grid.names_of(route_idx), float(cost), expanded, ties,
                      None, planner, truncated)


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
def _ratio(grid: Grid) -> float:
    """Smallest weight per mm of straight-line span (and of tape length): keeps h consistent."""
    if "planning.ratio" not in grid._cache:
        span = np.hypot(*(grid.xy[grid.dst] - grid.xy[grid.src]).T)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(span > 0, grid.weight / span, np.inf)
        r = float(ratio.min()) if len(ratio) else 0.0
        grid._cache["planning.ratio"] = min(r, grid.min_weight_per_mm()) if np.isfinite(r) else 0.0
    return grid._cache["planning.ratio"]


def _heuristic_np(grid: Grid, t: int) -> np.ndarray:
    """Straight-line distance to t × the smallest weight per mm of straight span: consistent."""
    return np.hypot(*(grid.xy - grid.xy[t]).T) * _ratio(grid)


def _heuristic(grid: Grid, t: int) -> list[float]:
    """The A* heuristic as a Python list (for the pure-Python searches)."""
    return _heuristic_np(grid, t).tolist()


def _csr_rows(grid: Grid) -> np.ndarray:
    """Row (source node) of every stored entry of grid.csr(), cached with it."""
    if "planning.rows" not in grid._cache:
        m = grid.csr()
        grid._cache["planning.rows"] = np.repeat(np.arange(len(grid)), np.diff(m.indptr))
    return grid._cache["planning.rows"]


def _route_cost(grid: Grid, route: list[int]) -> float:
    """Sum of the edge weights along a node-index route, added in route order."""
    m, n = grid.csr(), len(grid)
    if "planning.keys" not in grid._cache:
        grid._cache["planning.keys"] = _csr_rows(grid) * n + m.indices
    keys = grid._cache["planning.keys"]
    u, v = np.asarray(route[:-1]), np.asarray(route[1:])
    cost = 0.0
    for w in m.data[np.searchsorted(keys, u * n + v)].tolist():
        cost += w
    return cost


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


# ----- fastest (turn-aware) ---------------------------------------------------------------
_STATIC: weakref.WeakKeyDictionary[Grid, dict] = weakref.WeakKeyDictionary()


def _csr_with_positions(rows: np.ndarray, cols: np.ndarray, cost: np.ndarray, n: int):
    """CSR (rows sorted, columns sorted within a row) and where each input entry landed."""
    from scipy.sparse import csr_matrix

    order = np.lexsort((cols, rows))
    where = np.empty_like(order)
    where[order] = np.arange(len(order))
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    m = csr_matrix((cost[order], cols[order], indptr), shape=(n, n))
    return m, where


def _state_graph(grid: Grid, control: ControlConfig):
    """CSR over (node, compass heading) states: drive along an edge, or turn 90° in place.

    Driving an edge takes its length at `control.speed_mm_s` or the edge's speed limit,
    whichever is lower, plus its penalty (and class cost) taken as seconds. The structure
    is built once per grid and speeds (positions and lengths do not change); blocked edges
    only set their drive entries to inf, so a re-plan after a block is cheap.
    """
    key = ("planning.states", control.speed_mm_s, control.turn_speed_deg_s)
    if key in grid._cache:
        return grid._cache[key]
    static = _STATIC.setdefault(grid.base, {})
    if key not in static:
        ek = edge_compass(grid)
        straight = np.flatnonzero(ek >= 0)
        n = len(grid)
        src, dst, k = grid.src[straight], grid.dst[straight], ek[straight]
        turn = 90.0 / control.turn_speed_deg_s
        base = np.arange(n * 4)
        node, hk = np.divmod(base, 4)
        rows = np.concatenate([src * 4 + k, base, base])
        cols = np.concatenate([dst * 4 + k, node * 4 + (hk + 1) % 4, node * 4 + (hk - 1) % 4])
        # drive: tape length at the edge's speed (its limits applied), plus its penalty and
        # class cost as seconds
        drive = grid.length[straight] / grid.speed_mm_s(control.speed_mm_s)[straight]
        if grid.rules is not None:
            drive = drive + (grid.weight - grid.cost)[straight]
        cost = np.concatenate([drive, np.full(2 * n * 4, turn)])
        fwd, fpos = _csr_with_positions(rows, cols, cost, 4 * n)
        rev, rpos = _csr_with_positions(cols, rows, cost, 4 * n)
        static[key] = (ek, straight, fwd, rev, fpos[:len(straight)], rpos[:len(straight)], turn)
    ek, straight, fwd, rev, fpos, rpos, turn = static[key]
    mask = grid.active_mask()
    bad = np.flatnonzero(mask & (ek < 0))
    if len(bad):
        raise diagonal_error(grid, int(bad[0]))
    off = ~mask[straight]
    if off.any():
        from scipy.sparse import csr_matrix

        fdata, rdata = fwd.data.copy(), rev.data.copy()
        fdata[fpos[off]] = INF
        rdata[rpos[off]] = INF
        fwd = csr_matrix((fdata, fwd.indices, fwd.indptr), shape=fwd.shape, copy=False)
        rev = csr_matrix((rdata, rev.indices, rev.indptr), shape=rev.shape, copy=False)
    grid._cache[key] = (fwd, rev, turn)
    return grid._cache[key]


def _fewest_turns_states(
    src: int,
    targets: dict[int, float],
    dist: Callable[[int], float],
    preds: Callable[[int], list[tuple[int, float]]],
) -> list[int] | None:
    """`fastest`'s tie-break over (node, heading) states (state = node·4 + compass index).

    Like `_fewest_turns`, on the tight state edges that lead back to the goal states
    (`targets`: goal state -> quarter turns of its final turn): a change of state at the
    same node is one quarter turn. Returns the node route with the fewest quarter turns,
    the lowest next node first on a tie; None when the labels do not form such a graph.
    """
    into, out = _tight_graph(list(targets), dist, preds)
    if src not in into:
        return None
    togo: dict[int, float] = {}
    for v in sorted(into, key=dist, reverse=True):
        options = [float(u // 4 == v // 4) + togo[u] for u in out[v] if u in togo]
        if v in targets:
            options.append(targets[v])
        if not options:
            return None
        togo[v] = min(options)
    route, state = [src // 4], src
    while not (state in targets and togo[state] >= targets[state] - 1e-9):
        # every state at this node reachable by turns that keep the minimum, then a drive
        here, frontier, drives = {state}, [state], []
        while frontier:
            x = frontier.pop()
            for y in out[x]:
                step = float(y // 4 == x // 4)
                if y not in togo or abs(step + togo[y] - togo[x]) > 1e-9:
                    continue
                if y // 4 == x // 4:
                    if y not in here:
                        here.add(y)
                        frontier.append(y)
                else:
                    drives.append((y // 4, y))
            if x in targets and abs(targets[x] - togo[x]) <= 1e-9 and x != state:
                drives.append((-1, x))  # turning here finishes the route at the goal
        if not drives or len(route) > len(into):
            return None
        node, state = min(drives)
        if node < 0:
            break
        route.append(node)
    return route


def fastest(
    grid: Grid,
    start: str,
    goal: str,
    *,
    start_heading: float | None = None,
    goal_heading: float | None = None,
    control: ControlConfig | None = None,
    ties: bool = True,
    **_: Any,
) -> PlanResult:
    """Least time over (node, heading) states: length / speed + 90°/turn speed per quarter turn."""
    from scipy.sparse.csgraph import dijkstra as sp_dijkstra

    control = control or ControlConfig()
    if start_heading is None:
        raise InputError("fastest: the start heading is needed to plan turns")
    s, t = grid.node_index(start), grid.node_index(goal)
    k0 = compass_index(start_heading, "start heading")
    kg = None if goal_heading is None else compass_index(goal_heading, "goal heading")
    fwd, rev, turn = _state_graph(grid, control)

    def final_turn(k: int) -> float:
        return 0.0 if kg is None else min((kg - k) % 4, (k - kg) % 4) * turn

    if s == t:
        return PlanResult(True, [], final_turn(k0), 0, planner="fastest")
    src_state = s * 4 + k0
    dist, pred = sp_dijkstra(fwd, directed=True, indices=src_state, return_predecessors=True)
    expanded = int(np.isfinite(dist).sum())
    totals = [float(dist[t * 4 + k]) + final_turn(k) for k in range(4)]
    best = min(totals)
    if not math.isfinite(best):
        return _unreachable(grid, "fastest", s, t, expanded)
    k_best = totals.index(best)
    states = _walk_back(pred, src_state, t * 4 + k_best)
    route_idx = [states[0] // 4]
    for st in states[1:]:
        if st // 4 != route_idx[-1]:
            route_idx.append(st // 4)
    targets = {t * 4 + k: final_turn(k) / turn for k in range(4)
               if abs(totals[k] - best) <= _tol(best)}
    preds = _csr_preds(rev)
    paths, truncated = _tie_paths(list(targets), src_state, lambda v: float(dist[v]), preds,
                                  lambda st: st // 4, MAX_TIES + 2 if ties else 2)
    if len(paths) > 1:
        better = _fewest_turns_states(src_state, targets, lambda v: float(dist[v]), preds)
        route_idx = better if better is not None else route_idx
    tie_list: list[list[str]] = []
    if ties:
        others = sorted(p for p in paths if p != tuple(route_idx))
        truncated = truncated or len(others) > MAX_TIES
        tie_list = [[grid.names[i] for i in p] for p in others[:MAX_TIES]]
    else:
        truncated = False
    return PlanResult(True, [grid.names[i] for i in route_idx], best, expanded, tie_list,
                      None, "fastest", truncated)


class Planner(Protocol):
    """What every planner is: plan on `grid` (its blocked edges left out) from `start` to
    `goal`. Headings are world degrees (needed by `fastest`, ignored by the others);
    `control` gives `fastest` its speeds; `ties=False` skips listing equal-cost routes."""

    def __call__(self, grid: Grid, start: str, goal: str, *,
                 start_heading: float | None = None, goal_heading: float | None = None,
                 control: ControlConfig | None = None, ties: bool = True) -> PlanResult: ...


#: The planners by the name a mission (`planner:`) or `--planner` gives them.
PLANNERS: dict[str, Planner] = {
    "greedy": greedy,
    "dijkstra": dijkstra,
    "bfs": bfs,
    "dfs": dfs,
    "astar": astar,
    "fastest": fastest,
}


def planner_named(name: object, key: str = "planner") -> Planner:
    """The planner called `name`; anything else is a ConfigError naming `key`."""
    if isinstance(name, str) and name in PLANNERS:
        return PLANNERS[name]
    raise ConfigError(key, f"{describe(name)} is not a planner (planners: {', '.join(PLANNERS)})")


def plan_from(
    grid: Grid,
    planner: str | Planner,
    start: str,
    heading: float | None,
    goal: str,
    goal_heading: float | None = None,
    control: ControlConfig | None = None,
    *,
    blocked: Iterable[tuple[str, str]] = (),
    ties: bool = True,
) -> PlanResult:
    """Plan with `planner` (a registered name, or a planner itself) from a node and heading,
    the directed edges `blocked` (name pairs) left out; the first plan and every re-plan."""
    fn = planner_named(planner) if isinstance(planner, str) else planner
    for what, node in (("start", start), ("goal", goal)):
        if node not in grid:
            raise InputError(f"{what} {node!r} is not a node of grid {grid.name} "
                             f"(nodes: {grid.describe_nodes()})")
    return fn(grid.with_blocked(blocked), start, goal, start_heading=heading,
              goal_heading=goal_heading, control=control, ties=ties)
