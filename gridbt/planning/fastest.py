"""`fastest`: least time over (node, compass heading) states, turns in place included.

Driving an edge takes its tape length at the cruise speed or the edge's speed limit,
whichever is lower, plus its penalty and class cost as seconds; a quarter turn in place
takes 90° at the turn speed. Ties and their fewest-turns choice work on the states.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from gridbt.control.config import ControlConfig
from gridbt.errors import InputError
from gridbt.planning.graph import (
    _STATIC,
    INF,
    MAX_TIES,
    PlanResult,
    _csr_preds,
    _tol,
    _unreachable,
    _walk_back,
)
from gridbt.planning.ties import _tie_paths, _tight_graph
from gridbt.world.grid import Grid
from gridbt.world.motions import compass_index, diagonal_error, edge_compass


def _csr_with_positions(rows: np.ndarray, cols: np.ndarray, cost: np.ndarray,
                        n: int) -> tuple[Any, np.ndarray]:
    """CSR (rows sorted, columns sorted within a row) and where each input entry landed."""
    from scipy.sparse import csr_matrix

    order = np.lexsort((cols, rows))
    where = np.empty_like(order)
    where[order] = np.arange(len(order))
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    m = csr_matrix((cost[order], cols[order], indptr), shape=(n, n))
    return m, where


def _state_graph(grid: Grid, control: ControlConfig) -> tuple[Any, Any, float]:
    """CSR over (node, compass heading) states: drive along an edge, or turn 90° in place.

    Driving an edge takes its length at `control.speed_mm_s` or the edge's speed limit,
    whichever is lower, plus its penalty (and class cost) taken as seconds. The structure
    is built once per grid and speeds (positions and lengths do not change); blocked edges
    only set their drive entries to inf, so a re-plan after a block is cheap.
    """
    key = ("planning.states", control.speed_mm_s, control.turn_speed_deg_s)
    if key in grid._cache:
        cached: tuple[Any, Any, float] = grid._cache[key]
        return cached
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
    return fwd, rev, turn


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
