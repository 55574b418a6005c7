"""Obstacles on the route: detect them with the forward IR sensors, wait, back off, re-plan.

The guard branch (tree.py) is `Obstacle ahead?` → `Avoid obstacle`. The condition latches
an ObstacleState on the blackboard so the branch keeps the tick while the robot waits,
backs off and re-plans, even after the obstacle is out of the sensors' range.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from py_trees.common import Access, Status

from gridbt.behaviours.context import (
    MOTIONS,
    NAV,
    OBSTACLE,
    OUTCOME,
    PLAN,
    SENSORS,
    RobotBehaviour,
)
from gridbt.behaviours.route import Installer, Planner
from gridbt.grid import Grid
from gridbt.schema import doc

FORWARD_SENSORS = (8, 0, 1)  # at -40°, 0°, +40° from forward


@dataclass(frozen=True)
class ReplanConfig:
    """Mission section `replan:`: how often the route may be re-planned around obstacles."""

    max: int = doc("re-plans allowed in one mission", 5, ge=0)
    back_speed_mm_s: float = doc("speed when backing off to the node just left, mm/s", 120.0,
                                 gt=0)


@dataclass
class ObstacleState:
    """An obstacle being handled: which edge it blocks, how it was found, since when."""

    edge: tuple[str, str]
    source: str            # "ir" or "bumper"
    since: float
    distance_mm: float | None = None


class ObstacleAhead(RobotBehaviour):
    """Obstacle ahead? — a forward IR sensor (median of 3, debounced) sees something nearer
    than `guards.obstacle_m` on the edge being followed; stays true while it is handled."""

    def __init__(self, grid: Grid, obstacle_m: float, debounce: int, sensor_radius_mm: float,
                 name: str = "Obstacle ahead?") -> None:
        super().__init__(name)
        self.grid = grid
        self.obstacle_m = obstacle_m
        self.debounce = debounce
        self.sensor_radius_mm = sensor_radius_mm
        self._window: deque[tuple[float, ...]] = deque(maxlen=3)
        self._near = 0
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(SENSORS, access=Access.READ)
        self.bb.register_key(NAV, access=Access.READ)
        self.bb.register_key(OBSTACLE, access=Access.WRITE)


    def nearest_m(self) -> float:
        """Median-filtered distance of the nearest forward reading, m."""
        s = self.bb.get(SENSORS)
        self._window.append(tuple(s.distances_m[i] for i in FORWARD_SENSORS))
        per_sensor = zip(*self._window)
        return min(sorted(vals)[len(vals) // 2] for vals in per_sensor)

    def update(self) -> Status:
        if self.bb.get(OBSTACLE) is not None:
            return Status.SUCCESS
        nearest = self.nearest_m()
        nav = self.bb.get(NAV)
        if nav.edge is None or nearest >= self.obstacle_m:
            self._near = 0
            return Status.FAILURE
        # only what lies on the edge being followed counts; beyond its end node it is on
        # another edge, which is judged when (and if) the route follows that one
        ahead_mm = nearest * 1000.0 + self.sensor_radius_mm
        edge = self.grid.edge(*nav.edge)
        length = edge.length_mm if edge is not None else math.inf
        if nav.edge_travelled_mm + ahead_mm > length + self.sensor_radius_mm:
            self._near = 0
            return Status.FAILURE
        self._near += 1
        if self._near < self.debounce:
            return Status.FAILURE
        self._near = 0
        state = ObstacleState(nav.edge, "ir", self.bb.get(SENSORS).stamp, round(ahead_mm, 1))
        self.bb.set(OBSTACLE, state)
        self.context.event("obstacle", edge=list(nav.edge), distance_mm=state.distance_mm)
        return Status.SUCCESS



class BumperContact(RobotBehaviour):
    """Collision? — the bumper is pressed (latched while the contact is handled by re-planning)."""

    def __init__(self, name: str = "Collision?") -> None:
        super().__init__(name)
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(SENSORS, access=Access.READ)
        self.bb.register_key(NAV, access=Access.READ)
        self.bb.register_key(OBSTACLE, access=Access.WRITE)


    def update(self) -> Status:
        state = self.bb.get(OBSTACLE)
        if state is not None:
            return Status.SUCCESS if state.source == "bumper" else Status.FAILURE
        if not self.bb.get(SENSORS).bumper:
            return Status.FAILURE
        nav = self.bb.get(NAV)
        if nav.edge is None:
            # a contact while turning on a node: there is no edge to back off along
            self.bb.set(OBSTACLE, ObstacleState((nav.node, nav.node), "bumper",
                                                self.bb.get(SENSORS).stamp))
            return Status.SUCCESS
        edge = nav.edge
        self.bb.set(OBSTACLE, ObstacleState(tuple(edge), "bumper", self.bb.get(SENSORS).stamp))
        self.context.event("contact", edge=list(edge))
        return Status.SUCCESS


class AvoidObstacle(RobotBehaviour):
    """Avoid obstacle — stop, wait for the way to clear, else block the edge, back off to the
    node just left along the tape and re-plan from there with the current heading.

    RUNNING while it works; FAILURE when the obstacle left within the wait (the route then
    resumes); after a successful re-plan the new route is installed and the latch cleared;
    SUCCESS (which ends the mission) with reason "no route" when none is left.
    """

    def __init__(self, grid: Grid, planner: Planner, install: Installer,
                 replans_done: Callable[[], int], replan: ReplanConfig, wait_s: float,
                 clear_m: float, stop_margin_mm: float, name: str = "Avoid obstacle") -> None:
        super().__init__(name)
        self.grid = grid
        self.planner = planner
        self.install = install
        self.replans_done = replans_done
        self.replan = replan
        self.wait_s = wait_s
        self.clear_m = clear_m
        self.stop_margin_mm = stop_margin_mm
        self._state: ObstacleState | None = None
        self.bb = self.attach_blackboard_client(name=name)
        for key in (NAV, OBSTACLE, OUTCOME, PLAN, MOTIONS):
            self.bb.register_key(key, access=Access.WRITE)
        self.bb.register_key(SENSORS, access=Access.READ)
        self._phase = "wait"
        self._back: dict[str, Any] = {}


    def initialise(self) -> None:
        state = self.bb.get(OBSTACLE)
        if state is self._state:
            return  # resumed after a pause: carry on where it was
        self._state = state
        self._phase = "wait" if state is not None and state.source == "ir" else "block"
        self._back = {}

    def terminate(self, new_status: Status) -> None:
        if self.context is not None and self.status == Status.RUNNING:
            self.context.stop()
            self._back = {}  # re-measured from where the robot stands on resume

    def update(self) -> Status:
        state: ObstacleState | None = self.bb.get(OBSTACLE)
        if state is None:
            return Status.FAILURE
        if self._phase == "wait":
            return self._wait(state)
        if self._phase == "block":
            a, b = state.edge
            if a != b:
                self.grid.block(a, b)
                self.context.event("blocked", edge=[a, b],
                                   blocked=[list(e) for e in self.grid.blocked])
            self._phase = "back"
        if self._phase == "back":
            if self._back_off():
                return Status.RUNNING
            self._phase = "replan"
        return self._replan(state)

    def _wait(self, state: ObstacleState) -> Status:
        self.context.stop()
        now = self.context.clock.now()
        s = self.bb.get(SENSORS)
        clear = state.source == "ir" and min(s.distances_m[i] for i in FORWARD_SENSORS) \
            >= self.clear_m
        if clear and now - state.since > 0.3:
            self.bb.set(OBSTACLE, None)
            self.context.event("obstacle cleared", after_s=round(now - state.since, 2))
            return Status.FAILURE
        if now - state.since >= self.wait_s:
            self._phase = "block"
        return Status.RUNNING

    def _back_off(self) -> bool:
        """Drive backwards along the tape to the node just left; True while still going."""
        nav = self.bb.get(NAV)
        odom = self.bb.get(SENSORS).odometry
        if not self._back:
            travelled = max(0.0, nav.edge_travelled_mm) if nav.edge else 0.0
            self._back = {"start": odom, "travel": travelled}
            self.context.event("backing off", to=nav.last_node or nav.node,
                               distance_mm=round(travelled, 1))
        start, travel = self._back["start"], self._back["travel"]
        h = math.radians(start.phi_deg)
        back = -((odom.x - start.x) * math.cos(h) + (odom.y - start.y) * math.sin(h))
        left = travel - back
        if nav.edge is not None:
            nav.edge_travelled_mm = left
        if left <= self.stop_margin_mm:
            self.context.stop()
            if nav.edge is not None:
                nav.node = nav.edge[0]
            nav.edge = None
            nav.edge_travelled_mm = 0.0
            return False
        speed = min(self.replan.back_speed_mm_s, max(20.0, math.sqrt(2.0 * 300.0 * left)))
        heading_err = (odom.phi_deg - start.phi_deg + 180.0) % 360.0 - 180.0
        obs = self.context.observation
        vy = 0.0
        if obs is not None and not obs.lost and obs.offset_mm is not None:
            vy = max(-40.0, min(40.0, 1.5 * obs.offset_mm))
        self.context.command(-speed, vy, -2.0 * heading_err)
        return True

    def _replan(self, state: ObstacleState) -> Status:
        nav = self.bb.get(NAV)
        blocked = ", ".join(f"{a}→{b}" for a, b in self.grid.blocked)
        outcome = self.bb.get(OUTCOME)
        if self.replans_done() >= self.replan.max:
            self.context.stop()
            outcome.set("no route", f"re-plan limit of {self.replan.max} reached "
                        f"(blocked: {blocked})")
            self.context.event("no route", reason="re-plan limit", blocked=blocked)
            return Status.SUCCESS
        result, motions = self.planner(nav.node, nav.heading)
        if not result.ok:
            self.context.stop()
            outcome.set("no route", f"{result.reason} (blocked: {blocked})")
            self.context.event("no route", reason=result.reason, blocked=blocked)
            self.feedback_message = "no route"
            return Status.SUCCESS
        nav.done.clear()
        self.bb.set(PLAN, result)
        self.bb.set(MOTIONS, motions)
        self.install(motions, list(result.route))
        self.bb.set(OBSTACLE, None)
        self.context.event("replanned", route=list(result.route), cost=result.cost,
                           blocked=blocked)
        return Status.RUNNING
