"""Build the mission tree (DESIGN.md "The tree") from a mission and, optionally, a route.

Mission (Sequence, memory)
├── Plan route
├── Guarded execution (Selector, no memory)
│   ├── Collision guard: Collision? → Safe stop (collision)
│   ├── Battery guard:   Battery low? → Safe stop (battery low)
│   ├── Quit guard:      Quit requested? → Safe stop (quit)
│   ├── Pause:           Paused? → Hold still
│   ├── Obstacle guard:  Obstacle ahead? → Avoid obstacle (wait, block, back off, re-plan)
│   └── Route (Sequence, memory): Follow line A→D, Turn right at G, …
└── At goal I?
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import py_trees
from py_trees.composites import Selector, Sequence

from gridbt.behaviours.actions import HoldStill, SafeStop
from gridbt.behaviours.context import RobotContext
from gridbt.behaviours.guards import (
    AtNode,
    BatteryLow,
    CollisionDetected,
    GuardsConfig,
    Paused,
    QuitRequested,
)
from gridbt.behaviours.obstacles import AvoidObstacle, BumperContact, ObstacleAhead
from gridbt.behaviours.route import PlanRoute
from gridbt.mission import Mission
from gridbt.motions import route_motions
from gridbt.planning import PLANNERS, PlanResult
from gridbt.skills.follow_line import FollowLine
from gridbt.skills.turn import Turn

TURN_WORDS = {"L": "Turn left", "R": "Turn right", "U": "U-turn"}


def skill_for(index: int, motion: Any, mission: Mission) -> py_trees.behaviour.Behaviour:
    """One skill per motion, named for what it does ("Follow line A→D", "Turn right at G")."""
    if motion.kind == "S":
        a, b = motion.edge
        edge = mission.grid.edge(a, b)
        return FollowLine(index, (a, b), edge.length_mm, mission.control, mission.guards,
                          mission.vision, name=f"Follow line {a}→{b}")
    return Turn(index, motion.kind, motion.node, motion.heading_after, mission.control,
                mission.vision, name=f"{TURN_WORDS[motion.kind]} at {motion.node}")


def build_route(motions: list, mission: Mission) -> Sequence:
    """The Route subtree: one skill per motion, in order, with memory."""
    route = Sequence("Route", memory=True)
    route.add_children([skill_for(i, m, mission) for i, m in enumerate(motions)])
    return route


@dataclass
class MissionTree:
    """The tree and the handles the executive needs (root, guarded selector, re-plan count)."""

    root: py_trees.behaviour.Behaviour
    guarded: Selector
    mission: Mission
    context: RobotContext | None = None
    installs: int = 0
    routes: list[list[str]] = field(default_factory=list)

    @property
    def route(self) -> Sequence:
        return self.guarded.children[-1]

    def install(self, motions: list, route: list[str]) -> None:
        """Replace the Route subtree with one for `motions` (first plan or a re-plan)."""
        new = build_route(motions, self.mission)
        old = self.route
        if self.context is not None:
            for node in new.iterate():
                node.setup(context=self.context)
        self.guarded.replace_child(old, new)
        self.installs += 1
        self.routes.append(route)


def planner_for(mission: Mission):
    """plan(node, heading) -> (PlanResult, motions) with the mission's planner and goal."""
    fn = PLANNERS[mission.planner]

    def plan(node: str, heading: float) -> tuple[PlanResult, list]:
        result = fn(mission.grid, node, mission.goal.node, start_heading=heading,
                    goal_heading=mission.goal.heading, control=mission.control)
        if not result.ok:
            return result, []
        steps = route_motions(mission.grid, result.route, heading, mission.goal.heading, at=node)
        return result, steps.items
    return plan


def build_tree(mission: Mission, motions: list | None = None) -> MissionTree:
    """The mission tree; with `motions` the route subtree is expanded already (for `dot`)."""
    guards: GuardsConfig = mission.guards
    holder: dict[str, MissionTree] = {}
    planner = planner_for(mission)

    def install(m: list, r: list[str]) -> None:
        holder["tree"].install(m, r)

    def avoid(name: str, wait_s: float) -> AvoidObstacle:
        return AvoidObstacle(mission.grid, planner, install,
                             lambda: holder["tree"].installs - 1, mission.replan, wait_s,
                             guards.obstacle_m, mission.control.stop_margin_mm, name=name)

    if guards.on_collision == "replan":
        collision = Sequence("Collision guard", memory=False,
                             children=[BumperContact(), avoid("Back off and re-plan", 0.0)])
    else:
        collision = Sequence("Collision guard", memory=False,
                             children=[CollisionDetected(), SafeStop("collision")])
    guarded = Selector("Guarded execution", memory=False)
    guarded.add_children([
        collision,
        Sequence("Battery guard", memory=False,
                 children=[BatteryLow(guards.battery_min_v, guards.battery_debounce_s),
                           SafeStop("battery low")]),
        Sequence("Quit guard", memory=False, children=[QuitRequested(), SafeStop("quit")]),
        Sequence("Pause", memory=False, children=[Paused(), HoldStill()]),
        Sequence("Obstacle guard", memory=False, children=[
            ObstacleAhead(mission.grid, guards.obstacle_m, guards.obstacle_debounce,
                          guards.sensor_radius_mm),
            avoid("Avoid obstacle", guards.obstacle_wait_s)]),
        build_route(motions or [], mission),
    ])
    plan = PlanRoute(planner, install)
    root = Sequence("Mission", memory=True,
                    children=[plan, guarded, AtNode(mission.goal.node)])
    tree = MissionTree(root=root, guarded=guarded, mission=mission)
    holder["tree"] = tree
    return tree
