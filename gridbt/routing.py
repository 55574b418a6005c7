"""A mission's route: plan from a node and heading (the run's blocked edges left out) and
turn the route into motions.

Kept apart from the tree (no py_trees) so that `gridbt plan` and the tree's planning
behaviours share one way of planning a mission.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import NamedTuple

from gridbt.mission import Mission
from gridbt.motions import Motion, route_motions
from gridbt.planning import PLANNERS, PlanResult, plan_from


class RoutePlan(NamedTuple):
    """A plan and its motions (no motions when the plan failed)."""

    result: PlanResult
    motions: list[Motion]


#: plan(node, heading, blocked edges) -> RoutePlan, for one mission.
RoutePlanner = Callable[[str, float, Iterable[tuple[str, str]]], RoutePlan]


def plan_route(mission: Mission, node: str, heading: float,
               blocked: Iterable[tuple[str, str]] = (), *, planner: str | None = None,
               ties: bool = True) -> RoutePlan:
    """Plan from `node` facing `heading` to the mission's goal with its planner (or
    `planner`), leaving out `blocked` (directed edges as name pairs)."""
    fn = PLANNERS[planner or mission.planner]   # the name was checked when it was read
    result = plan_from(mission.grid, fn, node, heading, mission.goal.node,
                       mission.goal.heading, mission.control, blocked=blocked, ties=ties)
    if not result.ok:
        return RoutePlan(result, [])
    steps = route_motions(mission.grid, result.route, heading, mission.goal.heading, at=node)
    return RoutePlan(result, steps.items)


def route_planner(mission: Mission) -> RoutePlanner:
    """The mission's planner as the tree calls it: plan(node, heading, blocked)."""

    def plan(node: str, heading: float, blocked: Iterable[tuple[str, str]] = ()) -> RoutePlan:
        return plan_route(mission, node, heading, blocked, ties=False)

    return plan
