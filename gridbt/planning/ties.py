"""Ties: every other route of the optimal cost, and among them the one with the fewest turns.

The optimal planners report ties: every other route of the same optimal cost. They are
found by walking back from the goal over "tight" in-edges (dist[u] + w == dist[v]) of the
planner's own distance labels, so they cost little beyond the search itself; at most
MAX_TIES are listed (`ties_truncated` says when more exist).

Among routes of equal cost every planner takes the one with the fewest turns (quarter
turns, a U-turn counts two, including the turn from the start heading and the final turn
to the goal heading), then the first in the order ties are listed: on an open grid a
staircase and an L-shaped route cost the same, but on a robot every turn costs seconds.
The choice is a small dynamic programme over the same tight edges, run only when a tie
exists (`_finish` assembles a search's result this way).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Iterator

import numpy as np

from gridbt.planning.graph import (
    INF,
    MAX_TIES,
    REL_EPS,
    PlanResult,
    _csr_preds,
    _heading_of,
    _quarters,
    _tol,
)
from gridbt.world.grid import Grid
from gridbt.world.motions import AXIS_TOL_DEG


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
    result: np.ndarray = np.repeat(starts + counts - ends, counts) + np.arange(total)
    return result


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
