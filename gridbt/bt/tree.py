"""Build the mission tree from a mission and, optionally, a route (for `gridbt dot`).

Mission (Sequence, memory)
├── Plan route
├── Guarded execution (Selector, no memory)
│   ├── Robot guard:     Refused or stalled? → Safe stop (refused or stalled)
│   ├── Collision guard: Collision? → Safe stop (collision)
│   ├── Battery guard:   Battery low? → Safe stop (battery low)
│   ├── Quit guard:      Quit requested? → Safe stop (quit)
│   ├── Pause:           Paused? → Hold still
│   ├── Obstacle guard:  Obstacle ahead? → Avoid obstacle (wait, block, back off, re-plan)
│   └── Route (Sequence, memory): Follow line A→D, Turn right at G, …, At H, …
└── At goal I?

The guards are re-checked every tick, highest first; the first that holds takes the tick
(and, for a safe stop, ends the mission). Plugin guards (`behaviours.guards`) go where
their `priority:` puts them, each as `X guard: X → Safe stop (reason)`. After a motion
that arrives at a node with `behaviours.at_nodes`, the Route has an "At NODE" step that
runs them. Re-planning replaces the Route subtree in place (`MissionTree.install`).

A mission with `stops:` has one Visit sequence per stop instead, each planned when it
starts, from where the robot stands (so re-planning, pause and the guards work per stop):

Mission (Sequence, memory)
├── Visit C (Sequence, memory)
│   ├── Plan route to C
│   ├── Guarded execution (Selector, no memory): the guards, then
│   │   └── Route (Sequence, memory): …, Stop at C (Reached C, Wait 3 s, its actions)
│   └── At C?
├── Visit G (Sequence, memory) …
└── Visit A (Sequence, memory) …
"""

from __future__ import annotations

import math
import uuid

import numpy as np
import py_trees
from py_trees.composites import Selector, Sequence

from gridbt.bt.actions import HoldStill, SafeStop
from gridbt.bt.context import RobotContext
from gridbt.bt.guards import (
    AtNode,
    BatteryLow,
    CollisionDetected,
    Paused,
    QuitRequested,
    robot_guard,
)
from gridbt.bt.obstacles import BumperContact, ObstacleAhead, avoid_obstacle
from gridbt.bt.route import PlanRoute
from gridbt.bt.skills.at_node import NodeActions
from gridbt.bt.skills.base import RouteStep, Skill
from gridbt.bt.skills.follow_line import FollowLine, LineRun
from gridbt.bt.skills.markers import RunMarkers
from gridbt.bt.skills.turn import Turn
from gridbt.bt.stops import stop_actions
from gridbt.mission.legs import Leg, RoutePlanner, route_planner
from gridbt.mission.loading import Mission, Stop
from gridbt.mission.plugins import GuardSpec
from gridbt.world.grid import Grid
from gridbt.world.motions import Motion

TURN_WORDS = {"L": "Turn left", "R": "Turn right", "U": "U-turn"}


def tape_crosses(grid: Grid, node: str, came_from: str) -> bool:
    """Is there tape across the line at `node` for a robot arriving from `came_from` (an
    edge at the node more than 10° off that line), i.e. a crossing the camera can see? The
    end of a line of tape has none."""
    i, j = grid.index[node], grid.index[came_from]
    (x, y), (xa, ya) = grid.position(node), grid.position(came_from)
    u = np.array([x - xa, y - ya]) / max(math.hypot(x - xa, y - ya), 1e-9)
    src, dst = np.asarray(grid.src), np.asarray(grid.dst)
    others = set(dst[src == i].tolist()) | set(src[dst == i].tolist())
    for k in others - {i, j}:
        xk, yk = grid.position(grid.names[k])
        v = np.array([xk - x, yk - y]) / max(math.hypot(xk - x, yk - y), 1e-9)
        if abs(u[0] * v[1] - u[1] * v[0]) > math.sin(math.radians(10.0)):
            return True
    return False


def skill_for(index: int, motion: Motion, mission: Mission) -> Skill:
    """One skill per motion, named for what it does ("Follow line A→D", "Turn right at G").

    An edge followed alone is a run of one edge (its speed limit, an edge rule, applies)."""
    if motion.kind == "S":
        assert motion.edge is not None
        a, b = motion.edge
        edge = mission.grid.edge(a, b)
        assert edge is not None, f"route edge {a}→{b} is not on the grid"
        cruise = mission.control.speed_mm_s
        speed = mission.grid.edge_speed_mm_s(a, b, cruise)
        run = LineRun([(a, b)], [edge.length_mm], mission.control, mission.guards,
                      mission.vision, limits_mm_s=[speed if speed < cruise else None],
                      crossings=[tape_crosses(mission.grid, b, a)],
                      markers=RunMarkers.for_run(mission.grid, [(a, b)], [edge.length_mm]))
        return FollowLine(index, (a, b), edge.length_mm, mission.control, mission.guards,
                          mission.vision, name=f"Follow line {a}→{b}", run=run)
    assert motion.node is not None
    return Turn(index, motion.kind, motion.node, motion.heading_after, mission.control,
                mission.vision, name=f"{TURN_WORDS[motion.kind]} at {motion.node}")


class Route(Sequence):
    """The Route (Sequence, memory): route steps in order, each with its own index.

    Only RouteSteps (skills, node actions) may be members: an interrupted sequence starts
    again from its first child, and a RouteStep that is done succeeds at once, so the route
    carries on where it stopped; anything else would run again after every pause.
    """

    def __init__(self, steps: list[py_trees.behaviour.Behaviour] | None = None) -> None:
        super().__init__("Route", memory=True)
        self.add_children(steps or [])

    def add_child(self, child: py_trees.behaviour.Behaviour) -> uuid.UUID:
        if not isinstance(child, RouteStep):
            raise TypeError(
                f"Route member {child.name!r} ({type(child).__name__}) is not a route step: "
                "every member of the Route must be a Skill or NodeActions with its own "
                "index, or it runs again after a pause (wrap actions in NodeActions)")
        taken = {c.index for c in self.children if isinstance(c, RouteStep)}
        if child.index in taken:
            raise TypeError(f"Route member {child.name!r} has index {child.index}, which "
                            "another step of the Route has already")
        return super().add_child(child)


def plugin_guard(spec: GuardSpec) -> Sequence:
    """A plugin guard: its condition, then a safe stop with the entry's reason."""
    return Sequence(f"{spec.name} guard", memory=False,
                    children=[spec.build(), SafeStop(spec.reason)])


def place_guards(builtin: list[tuple[str, py_trees.behaviour.Behaviour]],
                 plugins: tuple[GuardSpec, ...]) -> list[py_trees.behaviour.Behaviour]:
    """The built-in guards (by name, in priority order) with the plugin guards placed as
    their `priority:` says; several in one place keep the file's order."""
    first = [plugin_guard(g) for g in plugins if g.placement[0] == "first"]
    last = [plugin_guard(g) for g in plugins if g.placement[0] == "last"]
    out: list[py_trees.behaviour.Behaviour] = list(first)
    for name, guard in builtin:
        out += [plugin_guard(g) for g in plugins if g.placement == ("before", name)]
        out.append(guard)
        out += [plugin_guard(g) for g in plugins if g.placement == ("after", name)]
    return out + last


def build_route(motions: list[Motion], mission: Mission, stop: Stop | None = None,
                number: int = 0) -> Route:
    """The Route subtree: one skill per motion, in order; after a motion that arrives at a
    node with actions (`behaviours.at_nodes`), a NodeActions step for them; for a stop
    (number `number`, from 1), a last NodeActions step "Stop at C" with its actions.

    Consecutive straight edges (no turn, no actions between them) share one `LineRun`:
    one motion for the controller, which does not stop at the nodes in between; an edge
    with a speed limit (an edge rule) is driven at most that fast, braking for it ahead.
    """
    steps: list[py_trees.behaviour.Behaviour] = []
    i = 0
    while i < len(motions):
        m = motions[i]
        if m.kind != "S" or m.edge is None:
            steps.append(skill_for(len(steps), m, mission))
            i += 1
            continue
        group = [m]
        while (i + len(group) < len(motions) and motions[i + len(group)].kind == "S"
               and not mission.behaviours.actions_at(group[-1].edge[1])):  # type: ignore[index]
            group.append(motions[i + len(group)])
        edges = [g.edge for g in group if g.edge is not None]
        lengths: list[float] = []
        limits: list[float | None] = []
        cruise = mission.control.speed_mm_s
        for a, b in edges:
            edge = mission.grid.edge(a, b)
            assert edge is not None, f"route edge {a}→{b} is not on the grid"
            lengths.append(edge.length_mm)
            speed = mission.grid.edge_speed_mm_s(a, b, cruise)
            limits.append(speed if speed < cruise else None)
        run = LineRun(edges, lengths, mission.control, mission.guards, mission.vision,
                      limits_mm_s=limits,
                      crossings=[tape_crosses(mission.grid, b, a) for a, b in edges],
                      markers=RunMarkers.for_run(mission.grid, edges, lengths))
        for k, (a, b) in enumerate(edges):
            steps.append(FollowLine(len(steps), (a, b), lengths[k], mission.control,
                                    mission.guards, mission.vision,
                                    name=f"Follow line {a}→{b}", run=run, k=k))
        specs = mission.behaviours.actions_at(edges[-1][1])
        if specs:
            steps.append(NodeActions(len(steps), edges[-1][1], [s.build() for s in specs]))
        i += len(group)
    if stop is not None:
        steps.append(NodeActions(len(steps), stop.node, stop_actions(stop, number),
                                 name=f"Stop at {stop.node}"))
    return Route(steps)


class LegBranch:
    """One destination's part of the tree: its planner, its guarded selector (the guards,
    then its Route) and the routes installed for it."""

    def __init__(self, mtree: MissionTree, number: int, stop: Stop | None,
                 planner: RoutePlanner, motions: list[Motion]) -> None:
        self.mtree = mtree
        self.number = number          # 1-based; 0 for a mission with only a goal
        self.stop = stop
        self.planner = planner
        self.guarded = Selector("Guarded execution", memory=False)
        self.guarded.add_children([*mtree._guards(self), self._build(motions)])

    def _build(self, motions: list[Motion]) -> Route:
        return build_route(motions, self.mtree.mission, self.stop, self.number)

    @property
    def route(self) -> Route:
        route = self.guarded.children[-1]
        assert isinstance(route, Route)
        return route

    def install(self, motions: list[Motion], route: list[str]) -> None:
        """Replace this leg's Route subtree with one for `motions`."""
        new = self._build(motions)
        if self.mtree.context is not None:
            for node in new.iterate():
                node.setup(context=self.mtree.context)
        self.guarded.replace_child(self.route, new)
        self.mtree._installed(self, route, motions)


class MissionTree:
    """The mission's tree and the handles the executive needs: the root, the legs (one per
    stop, or one for the goal), the guarded selector and Route of the leg being driven,
    and the routes installed so far."""

    def __init__(self, mission: Mission, motions: list[Motion] | None = None,
                 planner: RoutePlanner | None = None,
                 leg_motions: list[list[Motion]] | None = None,
                 planned: list[Leg] | None = None) -> None:
        """`motions` expand the (first) route; `leg_motions`, with stops, each leg's;
        `planned` are the legs planned before the run (each leg's first plan is taken from
        there when the robot starts the leg where it was planned from, nothing blocked)."""
        if not mission.visit_ordered:
            raise ValueError("the mission's stops are not in visit order yet (order: best): "
                             "build the tree from the mission mission.legs.plan_mission gives")
        planned = planned or []
        self.mission = mission
        self.context: RobotContext | None = None
        self.installs = 0
        self.routes: list[list[str]] = []
        #: per installed route, the index of its leg and its motion letters
        self.route_legs: list[int] = []
        self.route_motions: list[list[str]] = []
        self.current = 0
        tolerance = 2.0 * mission.control.arrive_tolerance_mm
        if not mission.stops:
            first = motions or (leg_motions[0] if leg_motions else [])
            leg = LegBranch(self, 0, None, planner or route_planner(
                mission, planned=planned[0] if planned else None), first)
            self.legs = [leg]
            at_goal = AtNode(mission.goal.node, mission.goal.heading, tolerance_mm=tolerance)
            self.root: py_trees.behaviour.Behaviour = Sequence(
                "Mission", memory=True,
                children=[PlanRoute(leg.planner, leg.install), leg.guarded, at_goal])
            return
        self.legs = []
        visits = []
        expanded = list(leg_motions or [motions or []])
        for i, stop in enumerate(mission.stops):
            leg = LegBranch(self, i + 1, stop, route_planner(
                mission, stop.pose, planned[i] if i < len(planned) else None),
                      expanded[i] if i < len(expanded) else [])
            self.legs.append(leg)
            visits.append(Sequence(f"Visit {stop.node}", memory=True, children=[
                PlanRoute(leg.planner, leg.install, name=f"Plan route to {stop.node}", leg=i),
                leg.guarded, AtNode(stop.node, stop.heading, name=f"At {stop.node}?",
                                    tolerance_mm=tolerance)]))
        self.root = Sequence("Mission", memory=True, children=visits)

    @property
    def planner(self) -> RoutePlanner:
        """The planner of the leg being driven."""
        return self.legs[self.current].planner

    @property
    def guarded(self) -> Selector:
        """The guarded selector of the leg being driven."""
        return self.legs[self.current].guarded

    @property
    def route(self) -> Route:
        """The Route subtree of the leg being driven."""
        return self.legs[self.current].route

    def install(self, motions: list[Motion], route: list[str]) -> None:
        """Replace the Route subtree of the leg being driven (first plan or a re-plan)."""
        self.legs[self.current].install(motions, route)

    def _installed(self, leg: LegBranch, route: list[str], motions: list[Motion]) -> None:
        self.current = self.legs.index(leg)
        self.installs += 1
        self.routes.append(route)
        self.route_legs.append(self.current)
        self.route_motions.append([m.kind for m in motions])

    def abandoned(self) -> list[bool]:
        """Per installed route: was it given up for a re-plan of the same leg?"""
        return [any(j == leg for j in self.route_legs[i + 1:])
                for i, leg in enumerate(self.route_legs)]

    def _guards(self, leg: LegBranch) -> list[py_trees.behaviour.Behaviour]:
        m = self.mission
        guards = m.guards

        def avoid(source: str, name: str) -> Sequence:
            return avoid_obstacle(m.grid, leg.planner, leg.install, guards, m.replan,
                                  m.control.stop_margin_mm, m.vision, source=source, name=name)

        if guards.on_collision == "replan":
            collision = Sequence("Collision guard", memory=False, children=[
                BumperContact(), avoid("bumper", "Back off and re-plan")])
        else:
            collision = Sequence("Collision guard", memory=False,
                                 children=[CollisionDetected(), SafeStop("collision")])
        builtin: list[tuple[str, py_trees.behaviour.Behaviour]] = [
            # refused before anything moves (a bumper already pressed), or stalled
            ("robot", robot_guard(guards.stall_s, guards.bump_hold_s)),
            ("collision", collision),
            ("battery", Sequence("Battery guard", memory=False, children=[
                BatteryLow(guards.battery_min_v, guards.battery_debounce_s,
                           battery_type=guards.battery_type),
                SafeStop("battery low")])),
            ("quit", Sequence("Quit guard", memory=False,
                              children=[QuitRequested(), SafeStop("quit")])),
            ("pause", Sequence("Pause", memory=False, children=[Paused(), HoldStill()])),
            ("obstacle", Sequence("Obstacle guard", memory=False, children=[
                ObstacleAhead(m.grid, guards.obstacle_m, guards.obstacle_debounce,
                              guards.sensor_radius_mm),
                avoid("ir", "Avoid obstacle")])),
        ]
        return place_guards(builtin, m.behaviours.guards)


def build_tree(mission: Mission, motions: list[Motion] | None = None,
               leg_motions: list[list[Motion]] | None = None,
               planned: list[Leg] | None = None) -> MissionTree:
    """The mission tree; with `motions` (or, with stops, `leg_motions`) the route subtrees
    are expanded already (for `dot`); `planned`: the legs planned before the run."""
    return MissionTree(mission, motions, leg_motions=leg_motions, planned=planned)
