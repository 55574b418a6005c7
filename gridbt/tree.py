"""Build the mission tree from a mission and, optionally, a route (for `gridbt dot`).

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

The guards are re-checked every tick, highest first; the first that holds takes the tick
(and, for a safe stop, ends the mission). Re-planning replaces the Route subtree in place
(`MissionTree.install`).
"""

from __future__ import annotations

import py_trees
from py_trees.composites import Selector, Sequence

from gridbt.behaviours.actions import HoldStill, SafeStop
from gridbt.behaviours.context import RobotContext
from gridbt.behaviours.guards import AtNode, BatteryLow, CollisionDetected, Paused, QuitRequested
from gridbt.behaviours.obstacles import BumperContact, ObstacleAhead, avoid_obstacle
from gridbt.behaviours.route import PlanRoute
from gridbt.mission import Mission
from gridbt.motions import Motion
from gridbt.routing import RoutePlanner, route_planner
from gridbt.skills.base import Skill
from gridbt.skills.follow_line import FollowLine
from gridbt.skills.turn import Turn

TURN_WORDS = {"L": "Turn left", "R": "Turn right", "U": "U-turn"}


def skill_for(index: int, motion: Motion, mission: Mission) -> Skill:
    """One skill per motion, named for what it does ("Follow line A→D", "Turn right at G")."""
    if motion.kind == "S":
        assert motion.edge is not None
        a, b = motion.edge
        edge = mission.grid.edge(a, b)
        assert edge is not None, f"route edge {a}→{b} is not on the grid"
        return FollowLine(index, (a, b), edge.length_mm, mission.control, mission.guards,
                          mission.vision, name=f"Follow line {a}→{b}")
    assert motion.node is not None
    return Turn(index, motion.kind, motion.node, motion.heading_after, mission.control,
                mission.vision, name=f"{TURN_WORDS[motion.kind]} at {motion.node}")


def build_route(motions: list[Motion], mission: Mission) -> Sequence:
    """The Route subtree: one skill per motion, in order, with memory."""
    route = Sequence("Route", memory=True)
    route.add_children([skill_for(i, m, mission) for i, m in enumerate(motions)])
    return route


class MissionTree:
    """The mission's tree and the handles the executive needs: the root, the guarded
    selector whose last child is the Route, and the routes installed so far."""

    def __init__(self, mission: Mission, motions: list[Motion] | None = None,
                 planner: RoutePlanner | None = None) -> None:
        self.mission = mission
        self.planner = planner or route_planner(mission)
        self.context: RobotContext | None = None
        self.installs = 0
        self.routes: list[list[str]] = []
        self.guarded = Selector("Guarded execution", memory=False)
        self.guarded.add_children([*self._guards(), build_route(motions or [], mission)])
        self.root: py_trees.behaviour.Behaviour = Sequence("Mission", memory=True, children=[
            PlanRoute(self.planner, self.install), self.guarded, AtNode(mission.goal.node)])

    def _guards(self) -> list[py_trees.behaviour.Behaviour]:
        m = self.mission
        guards = m.guards

        def avoid(source: str, name: str) -> Sequence:
            return avoid_obstacle(m.grid, self.planner, self.install, guards, m.replan,
                                  m.control.stop_margin_mm, m.vision, source=source, name=name)

        if guards.on_collision == "replan":
            collision = Sequence("Collision guard", memory=False, children=[
                BumperContact(), avoid("bumper", "Back off and re-plan")])
        else:
            collision = Sequence("Collision guard", memory=False,
                                 children=[CollisionDetected(), SafeStop("collision")])
        return [
            collision,
            Sequence("Battery guard", memory=False,
                     children=[BatteryLow(guards.battery_min_v, guards.battery_debounce_s),
                               SafeStop("battery low")]),
            Sequence("Quit guard", memory=False, children=[QuitRequested(), SafeStop("quit")]),
            Sequence("Pause", memory=False, children=[Paused(), HoldStill()]),
            Sequence("Obstacle guard", memory=False, children=[
                ObstacleAhead(m.grid, guards.obstacle_m, guards.obstacle_debounce,
                              guards.sensor_radius_mm),
                avoid("ir", "Avoid obstacle")]),
        ]

    @property
    def route(self) -> Sequence:
        """The Route subtree now in the tree."""
        route = self.guarded.children[-1]
        assert isinstance(route, Sequence)
        return route

    def install(self, motions: list[Motion], route: list[str]) -> None:
        """Replace the Route subtree with one for `motions` (first plan or a re-plan)."""
        new = build_route(motions, self.mission)
        if self.context is not None:
            for node in new.iterate():
                node.setup(context=self.context)
        self.guarded.replace_child(self.route, new)
        self.installs += 1
        self.routes.append(route)


def build_tree(mission: Mission, motions: list[Motion] | None = None) -> MissionTree:
    """The mission tree; with `motions` the route subtree is expanded already (for `dot`)."""
    return MissionTree(mission, motions)
