"""A mission's routes: plan from a node and heading (the run's blocked edges left out) to a
stop and turn the route into motions; a mission with stops is planned leg by leg.

Kept apart from the tree (no py_trees) so that `gridbt plan` and the tree's planning
behaviours share one way of planning a mission.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from typing import NamedTuple

from gridbt.control.config import ControlConfig
from gridbt.errors import InputError
from gridbt.mission.loading import Mission, Stop
from gridbt.mission.order import arrival_heading, best_order, leg_costs
from gridbt.planning.graph import PlanResult
from gridbt.planning.registry import PLANNERS, plan_from
from gridbt.world.grid import Grid
from gridbt.world.motions import Motion, route_motions
from gridbt.world.pose import NodePose


class RoutePlan(NamedTuple):
    """A plan and its motions (no motions when the plan failed)."""

    result: PlanResult
    motions: list[Motion]


#: plan(node, heading, blocked edges) -> RoutePlan, for one mission and one stop.
RoutePlanner = Callable[[str, float, Iterable[tuple[str, str]]], RoutePlan]


def plan_route(mission: Mission, node: str, heading: float,
               blocked: Iterable[tuple[str, str]] = (), *, planner: str | None = None,
               ties: bool = True, goal: NodePose | None = None) -> RoutePlan:
    """Plan from `node` facing `heading` to `goal` (default: the mission's goal) with the
    mission's planner (or `planner`), leaving out `blocked` (directed edges as name pairs)."""
    goal = goal or mission.goal
    fn = PLANNERS[planner or mission.planner]   # the name was checked when it was read
    result = plan_from(mission.grid, fn, node, heading, goal.node, goal.heading,
                       mission.control, blocked=blocked, ties=ties)
    if not result.ok:
        return RoutePlan(result, [])
    steps = route_motions(mission.grid, result.route, heading, goal.heading, at=node)
    return RoutePlan(result, steps.items)


def route_planner(mission: Mission, goal: NodePose | None = None,
                  planned: Leg | None = None) -> RoutePlanner:
    """The mission's planner to `goal` (default: its goal) as the tree calls it:
    plan(node, heading, blocked). With `planned`, the leg as planned before the run
    (`plan_mission`, ties left out): asked from where that leg starts with nothing
    blocked, the first call answers with that plan instead of planning it again."""
    to = goal or mission.goal
    first = [planned] if planned is not None and planned.result.ok and planned.motions \
        and planned.result.planner == mission.planner \
        and (planned.stop.node, planned.stop.heading) == (to.node, to.heading) else []

    def plan(node: str, heading: float, blocked: Iterable[tuple[str, str]] = ()) -> RoutePlan:
        if first:
            leg = first.pop()
            blocked = frozenset(blocked)
            if (leg.node, leg.heading) == (node, heading) and not blocked:
                return RoutePlan(leg.result, list(leg.motions))
        return plan_route(mission, node, heading, blocked, ties=False, goal=goal)

    return plan


@dataclass
class Leg:
    """One leg of a mission: from a node and heading to a stop."""

    stop: Stop
    node: str
    heading: float
    result: PlanResult
    motions: list[Motion] = field(default_factory=list)
    #: why the route cannot be driven (a diagonal edge), when it cannot
    undrivable: InputError | None = None


def visit_order(grid: Grid, planner: str, control: ControlConfig, start: NodePose,
                heading: float, stops: list[Stop], fixed_last: bool = False) -> list[Stop]:
    """The stops in the order of least total cost with `planner` (the last one stays last
    when `fixed_last`: a mission's goal given with its stops)."""
    free = stops[:-1] if fixed_last else stops
    leg = leg_costs(grid, PLANNERS[planner], control)
    order, _ = best_order(leg, NodePose(start.node), heading,
                          [NodePose(s.node, s.heading) for s in free],
                          NodePose(stops[-1].node, stops[-1].heading) if fixed_last else None)
    return [free[i] for i in order] + (stops[-1:] if fixed_last else [])


def in_visit_order(mission: Mission, planner: str | None = None) -> Mission:
    """The mission with its stops in the order they are visited: `order: best` resolved
    with `planner` (default: the mission's); the mission itself when nothing is to order.
    The loaded mission is not changed; an order that cannot be found (a stop out of reach)
    is an InputError naming `order`."""
    planner = planner or mission.planner
    if mission.order != "best" or not mission.stops or \
            (mission.visit_ordered and planner == mission.planner):
        return mission
    given = sorted(mission.stops, key=lambda s: s.given)
    try:
        stops = visit_order(mission.grid, planner, mission.control, NodePose(mission.start.node),
                            mission.start_heading, given,
                            fixed_last=mission.ends_at_goal)
    except InputError as exc:
        raise InputError(f"order: {exc}") from None
    return replace(mission, stops=tuple(stops), goal=stops[-1].pose, visit_ordered=True)


def plan_legs(mission: Mission, planner: str | None = None, ties: bool = True,
              drivable: bool = True) -> list[Leg]:
    """Every leg of the mission, each planned from where the previous one arrives (as the
    tree plans each stop when it starts). With another `planner` than the mission's and
    `order: best`, the stops are ordered for it. Planning stops at the first leg
    without a route. With `drivable` False a route over a diagonal edge is kept (and says
    why it cannot be driven) instead of being an InputError."""
    return plan_mission(mission, planner, ties, drivable)[1]


def plan_mission(mission: Mission, planner: str | None = None, ties: bool = True,
                 drivable: bool = True) -> tuple[Mission, list[Leg]]:
    """`plan_legs`, and the mission with its stops in the order the legs visit them: what
    a run plans, once, before the robot moves."""
    planner = planner or mission.planner
    mission = in_visit_order(mission, planner)
    legs: list[Leg] = []
    node, heading = mission.start.node, mission.start_heading
    for stop in mission.destinations:
        fn = PLANNERS[planner]
        result = plan_from(mission.grid, fn, node, heading, stop.node, stop.heading,
                           mission.control, ties=ties)
        leg = Leg(stop, node, heading, result)
        legs.append(leg)
        if not result.ok:
            break
        try:
            leg.motions = route_motions(mission.grid, result.route, heading, stop.heading,
                                        at=node).items
        except InputError as exc:
            if drivable:
                raise
            leg.undrivable = exc
        heading = arrival_heading(mission.grid, result, heading, stop.heading)
        node = stop.node
    return mission, legs
