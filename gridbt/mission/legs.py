"""A mission's routes: plan from a node and heading (the run's blocked edges left out) to a
stop and turn the route into motions; a mission with stops is planned leg by leg.

Kept apart from the tree (no py_trees) so that `gridbt plan` and the tree's planning
behaviours share one way of planning a mission.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import NamedTuple

from gridbt.errors import InputError
from gridbt.mission.loading import Mission, Pose2, Stop, visit_order
from gridbt.mission.order import arrival_heading
from gridbt.planning.graph import PlanResult
from gridbt.planning.registry import PLANNERS, plan_from
from gridbt.world.motions import Motion, route_motions


class RoutePlan(NamedTuple):
    """A plan and its motions (no motions when the plan failed)."""

    result: PlanResult
    motions: list[Motion]


#: plan(node, heading, blocked edges) -> RoutePlan, for one mission and one stop.
RoutePlanner = Callable[[str, float, Iterable[tuple[str, str]]], RoutePlan]


def plan_route(mission: Mission, node: str, heading: float,
               blocked: Iterable[tuple[str, str]] = (), *, planner: str | None = None,
               ties: bool = True, goal: Pose2 | None = None) -> RoutePlan:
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


def route_planner(mission: Mission, goal: Pose2 | None = None) -> RoutePlanner:
    """The mission's planner to `goal` (default: its goal) as the tree calls it:
    plan(node, heading, blocked)."""

    def plan(node: str, heading: float, blocked: Iterable[tuple[str, str]] = ()) -> RoutePlan:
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


def plan_legs(mission: Mission, planner: str | None = None, ties: bool = True,
              drivable: bool = True) -> list[Leg]:
    """Every leg of the mission, each planned from where the previous one arrives (as the
    tree plans each stop when it starts). With another `planner` than the mission's and
    `order: best`, the stops are ordered again for it. Planning stops at the first leg
    without a route. With `drivable` False a route over a diagonal edge is kept (and says
    why it cannot be driven) instead of being an InputError."""
    planner = planner or mission.planner
    stops = list(mission.destinations)
    if mission.stops and mission.order == "best" and planner != mission.planner:
        stops = visit_order(mission.grid, planner, mission.control, mission.start,
                            sorted(stops, key=lambda s: s.given),
                            fixed_last=mission.ends_at_goal)
    legs: list[Leg] = []
    node, heading = mission.start.node, mission.start.heading
    for stop in stops:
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
    return legs
