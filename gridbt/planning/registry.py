"""The planners by name, and `plan_from`: the first plan and every re-plan go through it."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Protocol

from gridbt.config.schema import describe
from gridbt.control.config import ControlConfig
from gridbt.errors import ConfigError, InputError
from gridbt.planning.fastest import fastest
from gridbt.planning.graph import (
    PlanResult,
)
from gridbt.planning.searches import astar, bfs, dfs, dijkstra, greedy
from gridbt.world.grid import Grid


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
