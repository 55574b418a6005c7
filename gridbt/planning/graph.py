"""What every planner reads and returns: the result, the grid as CSR lists, costs, headings.

`PlanResult` is every planner's answer. The helpers read the grid's unblocked CSR matrix
(`grid.csr()`), cache what they derive from it on the grid (`grid._cache`, dropped with
the grid view) or, for what blocked edges do not change, on the base grid (`_STATIC`),
and give the searches, the tie-break and `fastest` one reading of "equal cost"
(`REL_EPS`), of headings and of the A* heuristic.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gridbt.world.grid import Grid
from gridbt.world.motions import AXIS_TOL_DEG

#: At most this many tie routes are reported per plan.
MAX_TIES = 100
#: Relative tolerance for "equal cost" (float sums along different routes).
REL_EPS = 1e-9
INF = math.inf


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
    result: tuple[list[int], list[int], list[float]] = grid._cache[key]
    return result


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


def _csr_preds(rev: Any) -> Callable[[int], list[tuple[int, float]]]:
    """In-edges (source, cost) of a node from a reversed CSR matrix."""
    indptr, indices, data = rev.indptr, rev.indices, rev.data

    def preds(v: int) -> list[tuple[int, float]]:
        a, b = indptr[v], indptr[v + 1]
        return list(zip(indices[a:b].tolist(), data[a:b].tolist(), strict=True))

    return preds


_STATIC: weakref.WeakKeyDictionary[Grid, dict] = weakref.WeakKeyDictionary()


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


def _ratio(grid: Grid) -> float:
    """Smallest weight per mm of straight-line span (and of tape length): keeps h consistent."""
    if "planning.ratio" not in grid._cache:
        span = np.hypot(*(grid.xy[grid.dst] - grid.xy[grid.src]).T)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(span > 0, grid.weight / span, np.inf)
        r = float(ratio.min()) if len(ratio) else 0.0
        grid._cache["planning.ratio"] = min(r, grid.min_weight_per_mm()) if np.isfinite(r) else 0.0
    result: float = grid._cache["planning.ratio"]
    return result


def _heuristic_np(grid: Grid, t: int) -> np.ndarray:
    """Straight-line distance to t × the smallest weight per mm of straight span: consistent."""
    result: np.ndarray = np.hypot(*(grid.xy - grid.xy[t]).T) * _ratio(grid)
    return result


def _heuristic(grid: Grid, t: int) -> list[float]:
    """The A* heuristic as a Python list (for the pure-Python searches)."""
    result: list[float] = _heuristic_np(grid, t).tolist()
    return result


def _csr_rows(grid: Grid) -> np.ndarray:
    """Row (source node) of every stored entry of grid.csr(), cached with it."""
    if "planning.rows" not in grid._cache:
        m = grid.csr()
        grid._cache["planning.rows"] = np.repeat(np.arange(len(grid)), np.diff(m.indptr))
    result: np.ndarray = grid._cache["planning.rows"]
    return result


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
