"""The order of a mission's stops: as given, or the order of least total cost (`best`).

A tour drives leg after leg, each planned from where the previous one ended (node and
heading), the way the mission tree plans each stop when it starts. `best_order` is exact:
a dynamic programme over (stops visited, last stop, heading on arrival) with the legs'
real planned costs, so with the turn-aware `fastest` planner the heading a leg arrives
with is part of the next leg's cost too. It is O(2^n · n²) legs' worth of bookkeeping and
at most (4n + 1) · n planner calls, so it is limited to MAX_BEST_STOPS stops.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from gridbt.control.config import ControlConfig
from gridbt.errors import InputError
from gridbt.planning.graph import REL_EPS, PlanResult
from gridbt.planning.registry import Planner, plan_from
from gridbt.world.grid import Grid
from gridbt.world.motions import route_motions
from gridbt.world.pose import NodePose

#: `order: best` is computed exactly up to this many stops.
MAX_BEST_STOPS = 10


def arrival_heading(grid: Grid, result: PlanResult, heading: float,
                    goal_heading: float | None) -> float:
    """The heading the robot has at the end of a planned leg: the goal heading if there is
    one, else that of the last edge driven (the start heading for an empty route)."""
    if goal_heading is not None:
        try:
            steps = route_motions(grid, result.route, heading, goal_heading, at=None)
        except InputError:
            return goal_heading
        return steps.items[-1].heading_after if steps.items else heading
    if len(result.route) < 2:
        return heading
    try:
        steps = route_motions(grid, result.route, heading)
        return steps.items[-1].heading_after
    except InputError:  # a diagonal edge: its own direction (the route cannot be driven)
        (xa, ya), (xb, yb) = (grid.position(n) for n in result.route[-2:])
        return math.degrees(math.atan2(yb - ya, xb - xa)) % 360.0


#: leg(from node, heading, to place) -> (cost, heading on arrival); math.inf when unreachable.
LegCost = Callable[[str, float, NodePose], tuple[float, float]]


def leg_costs(grid: Grid, planner: Planner, control: ControlConfig | None) -> LegCost:
    """Leg costs by planning each leg with `planner` (remembered: a leg is planned once)."""
    memo: dict[tuple[str, float, NodePose], tuple[float, float]] = {}

    def leg(node: str, heading: float, to: NodePose) -> tuple[float, float]:
        key = (node, heading, to)
        if key not in memo:
            r = plan_from(grid, planner, node, heading, to.node, to.heading, control, ties=False)
            memo[key] = ((r.cost, arrival_heading(grid, r, heading, to.heading)) if r.ok
                         else (math.inf, heading))
        return memo[key]

    return leg


def tour_cost(leg: LegCost, start: NodePose, heading: float, order: Sequence[NodePose]) -> float:
    """Total cost of visiting `order` from `start` facing `heading`, leg after leg."""
    total, node = 0.0, start.node
    for place in order:
        cost, heading = leg(node, heading, place)
        total += cost
        node = place.node
    return total


def best_order(leg: LegCost, start: NodePose, heading: float, stops: Sequence[NodePose],
               final: NodePose | None = None) -> tuple[list[int], float]:
    """The order of `stops` (indices) with the least total cost from `start` facing
    `heading`, ending at `final` when given (it is not reordered), and that cost.

    Arrivals at a stop with different headings are different states (the next leg's
    cost may depend on it: `fastest` counts turns, `greedy` breaks ties by them). Among
    orders of equal cost the first in lexicographic order of indices wins (the order as
    given when it is among the best).
    """
    n = len(stops)
    if n > MAX_BEST_STOPS:
        raise InputError(f"best is exact up to {MAX_BEST_STOPS} stops, not {n}: give them "
                         "in the order to visit them (order: as_given)")
    State = tuple[int, int, float]      # (visited mask, last stop or -1, heading)
    best: dict[State, tuple[float, float, tuple[int, ...]]] = {(0, -1, heading): (0.0, heading, ())}
    for _ in range(n):
        nxt: dict[State, tuple[float, float, tuple[int, ...]]] = {}
        for (mask, last, _), (cost, h, order) in sorted(best.items(), key=lambda kv: kv[1][2]):
            here = start.node if last < 0 else stops[last].node
            for j in range(n):
                if mask >> j & 1:
                    continue
                c, h2 = leg(here, h, stops[j])
                if not math.isfinite(c):
                    continue
                state = (mask | 1 << j, j, h2)
                total = cost + c
                old = nxt.get(state)
                if old is None or total < old[0] - REL_EPS * max(1.0, abs(total)) or (
                        abs(total - old[0]) <= REL_EPS * max(1.0, abs(total))
                        and order + (j,) < old[2]):
                    nxt[state] = (total, h2, order + (j,))
        best = nxt
    found: list[tuple[float, tuple[int, ...]]] = []
    for (_, last, _), (cost, h, order) in best.items():
        if final is not None:
            here = start.node if last < 0 else stops[last].node
            c, _ = leg(here, h, final)
            cost += c
        if math.isfinite(cost):
            found.append((cost, order))
    if not found:
        return list(range(n)), math.inf
    least = min(c for c, _ in found)
    order = min(o for c, o in found if c <= least + REL_EPS * max(1.0, abs(least)))
    return list(order), least
