"""Obstacles on the route: see them with the forward IR sensors, wait, block, back off, re-plan.

The recovery is a subtree of small leaves, each named for its phase so that the trace,
the live display and `gridbt dot` show which one is running:

    Obstacle guard (Sequence)
    ├── Obstacle ahead?                  condition: debounced IR reading on the edge, or latched
    └── Avoid obstacle (Sequence, memory)
        ├── Latch obstacle               the obstacle's edge and time go to the blackboard
        ├── Wait for the way to clear    RUNNING while waiting; FAILURE (route resumes) if it clears
        ├── Block edge                   the run's blocked edges gain the edge, both ways
        ├── Back off to the node         along the tape to the node just left
        └── Re-plan or stop (Selector)
            ├── Re-plan                  from that node and heading; installs the new route
            └── Safe stop (no route)

The latch (`ObstacleState` under the blackboard key `obstacle`) keeps the branch in charge
while the robot waits, backs off and re-plans, even once the obstacle is out of the
sensors' range; each phase marks itself done on it, so after a pause the subtree restarts
and skips to the phase it was in. A bumper contact with `guards.on_collision: replan` runs
the same leaves without the wait.
"""

from __future__ import annotations

import math
from collections import deque

from py_trees.behaviour import Behaviour
from py_trees.common import Access, Status
from py_trees.composites import Selector, Sequence

from gridbt.bt.actions import SafeStop
from gridbt.bt.context import (
    BLOCKED,
    FRAME,
    LINE,
    MOTIONS,
    NAV,
    OBSTACLE,
    OUTCOME,
    PLAN,
    REPLANS,
    SENSORS,
    NavState,
    ObstacleState,
    ReadsNav,
    RobotBehaviour,
)
from gridbt.bt.guard_config import GuardsConfig, ReplanConfig
from gridbt.bt.route import Installer
from gridbt.bt.skills.base import LineWatcher
from gridbt.control.collision import FORWARD_ANGLES_DEG, FORWARD_SENSORS
from gridbt.hw.interfaces import Pose, SensorFrame
from gridbt.mission.legs import RoutePlanner
from gridbt.perception.observation import VisionConfig
from gridbt.planning.searches import failure_name
from gridbt.world.grid import Grid

#: an obstacle nearer than this to the robot's path (beyond its body) is in the way, mm
PATH_CLEARANCE_MM = 30.0




def forward_min_m(sensors: SensorFrame) -> float:
    """Nearest of the forward IR readings this tick, m."""
    return min(sensors.distances_m[i] for i in FORWARD_SENSORS)


class ObstacleAhead(RobotBehaviour):
    """Obstacle ahead? — a forward IR sensor sees something nearer than `guards.obstacle_m`
    on the edge being followed; true while an obstacle seen by IR is latched. Only reads
    the blackboard.

    Each sensor's reading is the median of its last 2·`debounce`−1 readings: the guard
    trips once `debounce` of them are near (a clean approach trips on the `debounce`-th
    near reading), and noise around the threshold cannot hold it off as it would a run
    of consecutive near readings. A reading counts when the point it measures (along the
    sensor's axis, at -40°, 0° or +40°) lies within the robot's radius and
    `PATH_CLEARANCE_MM` of its way to the end node."""

    def __init__(self, grid: Grid, obstacle_m: float, debounce: int, sensor_radius_mm: float,
                 name: str = "Obstacle ahead?") -> None:
        super().__init__(name)
        self.grid = grid
        self.obstacle_m = obstacle_m
        self.debounce = debounce
        self.sensor_radius_mm = sensor_radius_mm
        # readings not yet taken count as far: the first `debounce`-1 cannot trip it
        far = (math.inf,) * len(FORWARD_SENSORS)
        self._window: deque[tuple[float, ...]] = deque([far] * (2 * debounce - 1),
                                                       maxlen=2 * debounce - 1)
        self.bb = self.attach_blackboard_client(name=name)
        for key in (SENSORS, NAV, OBSTACLE):
            self.bb.register_key(key, access=Access.READ)

    def filtered_m(self) -> tuple[float, ...]:
        """Take this tick's forward readings in; each sensor's median of its window, m."""
        s: SensorFrame = self.bb.get(SENSORS)
        self._window.append(tuple(s.distances_m[i] for i in FORWARD_SENSORS))
        return tuple(sorted(vals)[len(vals) // 2] for vals in zip(*self._window, strict=True))

    def nearest_m(self) -> float:
        """Median-filtered distance of the nearest forward sensor, m."""
        return min(self.filtered_m())

    def update(self) -> Status:
        dists = self.filtered_m()  # every tick, so the window is fresh once a latch ends
        state: ObstacleState | None = self.bb.get(OBSTACLE)
        if state is not None:
            return Status.SUCCESS if state.source == "ir" else Status.FAILURE
        nav: NavState = self.bb.get(NAV)
        if nav.edge is None:
            return Status.FAILURE
        # only what lies on the robot's way to the end node counts: a sensor's reading is
        # a point along its axis; beside the tape, or beyond the end node (on another edge,
        # judged when and if the route follows that one), it is not in the way
        edge = self.grid.edge(*nav.edge)
        remaining = (edge.length_mm if edge is not None else math.inf) - nav.edge_travelled_mm
        ahead = []
        for d, angle in zip(dists, FORWARD_ANGLES_DEG, strict=True):
            if d >= self.obstacle_m:
                continue
            r = d * 1000.0 + self.sensor_radius_mm
            forward = r * math.cos(math.radians(angle))
            side = abs(r * math.sin(math.radians(angle)))
            off = side if forward <= remaining else math.hypot(forward - remaining, side)
            if off <= self.sensor_radius_mm + PATH_CLEARANCE_MM:
                ahead.append(forward)
        if not ahead:
            return Status.FAILURE
        self.feedback_message = f"{min(ahead):.0f} mm ahead"
        return Status.SUCCESS


class BumperContact(RobotBehaviour):
    """Collision? — the bumper is pressed, or a contact is latched and being handled."""

    def __init__(self, name: str = "Collision?") -> None:
        super().__init__(name)
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(SENSORS, access=Access.READ)
        self.bb.register_key(OBSTACLE, access=Access.READ)

    def update(self) -> Status:
        state: ObstacleState | None = self.bb.get(OBSTACLE)
        if state is not None:
            return Status.SUCCESS if state.source == "bumper" else Status.FAILURE
        return Status.SUCCESS if self.bb.get(SENSORS).bumper else Status.FAILURE


class _ObstacleLeaf(ReadsNav, RobotBehaviour):
    """A leaf of the recovery: reads and updates the latched ObstacleState."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(OBSTACLE, access=Access.WRITE)
        self.bb.register_key(SENSORS, access=Access.READ)
        self.bb.register_key(NAV, access=Access.WRITE)

    @property
    def state(self) -> ObstacleState | None:
        state: ObstacleState | None = self.bb.get(OBSTACLE)
        return state

    def terminate(self, new_status: Status) -> None:
        if self.status == Status.RUNNING and self.has_context:
            self.context.stop()


class LatchObstacle(_ObstacleLeaf):
    """Latch obstacle — note the edge it blocks and when it was found (once per obstacle)."""

    def __init__(self, source: str, sensor_radius_mm: float = 0.0,
                 name: str | None = None) -> None:
        super().__init__(name or ("Latch contact" if source == "bumper" else "Latch obstacle"))
        self.source = source
        self.sensor_radius_mm = sensor_radius_mm

    def update(self) -> Status:
        self.context.stop()
        if self.state is not None:
            return Status.SUCCESS
        nav, s = self.nav, self.sensors
        # a contact while turning on a node: there is no edge to block or back off along
        edge = nav.edge if nav.edge is not None else (nav.node, nav.node)
        if self.source == "ir":
            ahead = round(forward_min_m(s) * 1000.0 + self.sensor_radius_mm, 1)
            self.bb.set(OBSTACLE, ObstacleState(edge, "ir", s.stamp, ahead))
            self.context.event("obstacle", edge=list(edge), distance_mm=ahead)
        else:
            self.bb.set(OBSTACLE, ObstacleState(edge, "bumper", s.stamp))
            if nav.edge is not None:
                self.context.event("contact", edge=list(edge))
        return Status.SUCCESS


class WaitForClear(_ObstacleLeaf):
    """Wait for the way to clear — stand still; FAILURE (the route resumes) once the forward
    sensors have been clear for a moment, SUCCESS when `wait_s` has passed without."""

    def __init__(self, wait_s: float, clear_m: float, clear_hold_s: float,
                 name: str = "Wait for the way to clear") -> None:
        super().__init__(name)
        self.wait_s = wait_s
        self.clear_m = clear_m
        self.clear_hold_s = clear_hold_s

    def update(self) -> Status:
        state = self.state
        if state is None:
            return Status.FAILURE
        if state.waited:
            return Status.SUCCESS
        self.context.stop()
        now = self.context.clock.now()
        if forward_min_m(self.sensors) >= self.clear_m and now - state.since > self.clear_hold_s:
            self.bb.set(OBSTACLE, None)
            self.context.event("obstacle cleared", after_s=round(now - state.since, 2))
            self.feedback_message = "cleared"
            return Status.FAILURE
        if now - state.since >= self.wait_s:
            state.waited = True
            return Status.SUCCESS
        self.feedback_message = f"{now - state.since:.1f} of {self.wait_s:g} s"
        return Status.RUNNING


class BlockEdge(_ObstacleLeaf):
    """Block edge — the run's blocked edges (blackboard `blocked`) gain the obstacle's edge,
    both ways, for the rest of the mission."""

    def __init__(self, grid: Grid, name: str = "Block edge") -> None:
        super().__init__(name)
        self.grid = grid
        self.bb.register_key(BLOCKED, access=Access.WRITE)

    def update(self) -> Status:
        state = self.state
        if state is None:
            return Status.FAILURE
        a, b = state.edge
        if a != b and not state.blocked:
            blocked: frozenset[tuple[str, str]] = self.bb.get(BLOCKED)
            blocked = blocked | {(a, b), (b, a)}
            self.bb.set(BLOCKED, blocked)
            self.context.event("blocked", edge=[a, b],
                               blocked=[list(e) for e in self.grid.with_blocked(blocked).blocked])
        state.blocked = True
        return Status.SUCCESS


class BackOff(_ObstacleLeaf):
    """Back off to the node — drive backwards along the tape to the node just left (camera
    still watching the tape ahead for the lateral offset); SUCCESS once there. After a
    bumper contact it first waits out the robot's own bump hold (`bump_hold_s` from the
    contact: the robot's daemon ignores motion then)."""

    def __init__(self, replan: ReplanConfig, stop_margin_mm: float,
                 vision: VisionConfig | None = None, name: str = "Back off to the node",
                 bump_hold_s: float = 0.0) -> None:
        super().__init__(name)
        self.bump_hold_s = bump_hold_s
        self.replan = replan
        self.stop_margin_mm = stop_margin_mm
        self.watcher = LineWatcher(vision)
        self.bb.register_key(LINE, access=Access.WRITE)
        self.bb.register_key(FRAME, access=Access.READ)
        self._start: Pose | None = None
        self._travel = 0.0
        self._offset_mm: float | None = None

    def initialise(self) -> None:
        self._start = None  # measured again from where the robot stands (also after a pause)

    def update(self) -> Status:
        state = self.state
        if state is None:
            return Status.FAILURE
        nav = self.nav
        if state.backed_off or nav.edge is None:
            state.backed_off = True
            return Status.SUCCESS
        odom = self.sensors.odometry
        if self._start is None and state.source == "bumper" and self._holding(state):
            self.context.stop()
            self.feedback_message = "the robot ignores motion just after a bump: waiting"
            return Status.RUNNING
        if self._start is None:
            self._start = odom
            self._travel = max(0.0, nav.edge_travelled_mm)
            self.context.event("backing off", to=nav.last_node or nav.edge[0],
                               distance_mm=round(self._travel, 1))
        obs = self.watcher.see(self.bb.get(FRAME), self.context.camera_model)
        if obs is not None:
            self.bb.set(LINE, obs)
            self._offset_mm = None if obs.lost else obs.offset_mm
        h = math.radians(self._start.phi_deg)
        back = -((odom.x - self._start.x) * math.cos(h) + (odom.y - self._start.y) * math.sin(h))
        left = self._travel - back
        nav.edge_travelled_mm = left
        if left <= self.stop_margin_mm:
            self.context.stop()
            nav.node = nav.edge[0]
            nav.edge = None
            nav.edge_travelled_mm = 0.0
            state.backed_off = True
            return Status.SUCCESS
        cfg = self.replan
        speed = min(cfg.back_speed_mm_s,
                    max(cfg.back_min_speed_mm_s, math.sqrt(2.0 * cfg.back_decel_mm_s2 * left)))
        heading_err = (odom.phi_deg - self._start.phi_deg + 180.0) % 360.0 - 180.0
        vy = 0.0
        if self._offset_mm is not None:
            vy = max(-cfg.back_max_vy_mm_s,
                     min(cfg.back_max_vy_mm_s, cfg.back_lateral_gain_per_s * self._offset_mm))
        self.context.command(-speed, vy, -cfg.back_heading_gain_per_s * heading_err)
        self.feedback_message = f"{left:.0f} mm to go"
        return Status.RUNNING


    def _holding(self, state: ObstacleState) -> bool:
        """Within `bump_hold_s` of the contact (the robot counts its hold from the bump)."""
        return float(self.sensors.stamp) - float(state.since) < self.bump_hold_s


class Replan(_ObstacleLeaf):
    """Re-plan — from the node the robot backed off to, with its heading and the run's blocked
    edges; installs the new route, clears the latch and is RUNNING for that tick (the guard
    lets go on the next one). FAILURE with the reason on the outcome when there is no route
    or the re-plan limit is reached."""

    def __init__(self, planner: RoutePlanner, install: Installer, limit: int,
                 name: str = "Re-plan") -> None:
        super().__init__(name)
        self.planner = planner
        self.install = install
        self.limit = limit
        for key in (OUTCOME, PLAN, MOTIONS, REPLANS, BLOCKED):
            self.bb.register_key(key, access=Access.WRITE)

    def update(self) -> Status:
        if self.state is None:
            return Status.FAILURE
        nav = self.nav
        blocked_set: frozenset[tuple[str, str]] = self.bb.get(BLOCKED)
        blocked = ", ".join(f"{a}→{b}" for a, b in sorted(blocked_set))
        done: int = self.bb.get(REPLANS)
        if done >= self.limit:
            return self._no_route("re-plan limit",
                                  f"re-plan limit of {self.limit} reached (blocked: {blocked})",
                                  blocked)
        result, motions = self.planner(nav.node, nav.heading, blocked_set)
        if not result.ok:
            return self._no_route(result.reason or "no route",
                                  f"{result.reason} (blocked: {blocked})", blocked,
                                  failure_name(result))
        nav.done.clear()
        self.bb.set(PLAN, result)
        self.bb.set(MOTIONS, motions)
        self.bb.set(REPLANS, done + 1)
        self.install(motions, list(result.route))
        self.bb.set(OBSTACLE, None)
        self.context.event("replanned", route=list(result.route), cost=result.cost,
                           blocked=blocked)
        self.feedback_message = " ".join(result.route)
        return Status.RUNNING

    def _no_route(self, why: str, detail: str, blocked: str, name: str = "no route"
                  ) -> Status:
        self.context.stop()
        self.bb.get(OUTCOME).set(name, detail)
        self.context.event("no route", reason=why, blocked=blocked)
        self.feedback_message = "no route"
        return Status.FAILURE


def avoid_obstacle(grid: Grid, planner: RoutePlanner, install: Installer,
                   guards: GuardsConfig, replan: ReplanConfig, stop_margin_mm: float,
                   vision: VisionConfig | None = None, *, source: str = "ir",
                   name: str = "Avoid obstacle") -> Sequence:
    """The recovery subtree (module doc); `source="bumper"` leaves out the wait."""
    leaves: list[Behaviour] = [LatchObstacle(source, guards.sensor_radius_mm)]
    if source == "ir":
        leaves.append(WaitForClear(guards.obstacle_wait_s, guards.obstacle_m,
                                   replan.clear_hold_s))
    leaves += [
        BlockEdge(grid),
        BackOff(replan, stop_margin_mm, vision, bump_hold_s=guards.bump_hold_s),
        Selector("Re-plan or stop", memory=False, children=[
            Replan(planner, install, replan.max), SafeStop("no route")]),
    ]
    return Sequence(name, memory=True, children=leaves)

