"""The tick loop: sense, tick the tree, enforce the safe stop, trace, display, summarise.

The safe-stop invariant lives here, in one place: whenever the tree leaves RUNNING, a
guard fires or an exception escapes a tick, the base is commanded to zero in that tick.
"""

from __future__ import annotations

import json
import math
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import py_trees
from py_trees.common import Status

from gridbt.behaviours.context import (
    BLOCKED,
    FRAME,
    LINE,
    MOTIONS,
    PLAN,
    REPLANS,
    RUN_KEYS,
    SENSORS,
    NavState,
    Outcome,
    RobotContext,
    first_values,
)
from gridbt.errors import GridbtError
from gridbt.hw.interfaces import Pose, SensorFrame
from gridbt.mission import Mission
from gridbt.observation import LineObservation
from gridbt.tracing import TreeTrace, map_info

if TYPE_CHECKING:
    from gridbt.tree import MissionTree


#: A tick observer: called after every tick with the executive (live display, tests).
Observer = Callable[["Executive"], None]


@dataclass
class Summary:
    """What `gridbt run --json` prints."""

    status: str
    reason: str | None
    route: list[str]
    motions: list[str]
    time_s: float
    distance_mm: float
    cross_track_rms_mm: float | None
    cross_track_max_mm: float | None
    replans: int
    ticks: int
    final_node: str | None
    final_heading_deg: float | None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out = {k: v for k, v in self.__dict__.items() if k != "extra"}
        out.update(self.extra)
        return out


def point_line_distance(p: tuple[float, float], a: tuple[float, float],
                        b: tuple[float, float]) -> float:
    """Distance from p to the infinite line through a and b (mm)."""
    (ax, ay), (bx, by), (px, py) = a, b, p
    dx, dy = bx - ax, by - ay
    norm = math.hypot(dx, dy)
    if norm == 0:
        return math.hypot(px - ax, py - ay)
    return abs(dx * (py - ay) - dy * (px - ax)) / norm


def _round(v: float, nd: int = 2) -> float:
    return round(float(v), nd)


class Executive:
    """Runs a mission tree against a RobotContext until it leaves RUNNING."""

    def __init__(
        self,
        mission: Mission,
        tree: MissionTree,
        context: RobotContext,
        trace: IO[str] | None = None,
        truth: Callable[[], Pose] | None = None,
        observers: list[Observer] | None = None,
        tape_node: Callable[[str], tuple[float, float]] | None = None,
        settle: Callable[[], Pose] | None = None,
    ) -> None:
        self.mission = mission
        self.mtree = tree
        self.context = context
        self.trace = trace
        self.truth = truth
        self.tape_node = tape_node or mission.grid.position  # where the tape really is
        self.observers = list(observers or [])
        #: the simulator's "let the robot come to rest, give its true pose" (None on
        #: hardware): ground truth at the end of a run
        self.settle = settle
        #: `final_error_mm` and `final_heading_error_deg`, once measured at rest, and when
        #: and where the robot came to rest
        self.final_truth: dict[str, float] = {}
        self.rest: dict[str, Any] = {}
        self.tree = py_trees.trees.BehaviourTree(tree.root)
        self.ticks = 0
        self.status = Status.INVALID
        self.outcome = Outcome()
        self.nav = NavState(node=mission.start.node, heading=float(mission.start.heading))
        self.error: str | None = None
        self.cross_track: list[float] = []
        self.path: list[tuple[float, float]] = []
        self.times: list[float] = []
        # per tick, aligned with `times` (the plot's time panel): measured and commanded
        # speed (mm/s), cross-track to the tape (truth, mm; NaN off an edge) and the
        # camera's line offset (mm; NaN when there is none)
        self.speed_mm_s: list[float] = []
        self.setpoint_mm_s: list[float] = []
        self.cross_track_at: list[float] = []
        self.line_offset_mm: list[float] = []
        self.odom_path: list[tuple[float, float]] = []
        self.event_log: list[dict[str, Any]] = []
        self.start_time = 0.0
        self.end_time: float | None = None    # when the tree left RUNNING
        self.sensors: SensorFrame | None = None
        self.contacts = 0
        self._bumper = False
        self.truth_phi_deg: float | None = None
        self.tree_trace = TreeTrace()
        #: this tick's trace record (built whether or not a trace is written; recorders
        #: such as the MCAP writer read it from a tick observer)
        self.record: dict[str, Any] | None = None
        self.bb = py_trees.blackboard.Client(name="Executive")
        for key in RUN_KEYS:
            self.bb.register_key(key, access=py_trees.common.Access.WRITE)

    # ----- set-up ----------------------------------------------------------------------
    def setup(self) -> None:
        """Give every key of this run its first value and hand the context to every behaviour.

        Whatever an earlier run left on the blackboard is overwritten here: the run starts
        from the mission alone (no blocked edges, no progress, no re-plans).
        """
        first = first_values(self.nav, self.outcome)
        for key in RUN_KEYS:
            self.bb.set(key, first[key])
        self.mtree.context = self.context
        self.tree.setup(context=self.context)
        self.start_time = self.context.clock.now()

    # ----- the loop --------------------------------------------------------------------
    def run(self) -> Summary:
        """Tick at the mission's rate until the tree leaves RUNNING (or time runs out)."""
        self.setup()
        period = 1.0 / self.mission.executive.tick_hz
        next_t = self.start_time
        try:
            while True:
                self.step()
                if self.status != Status.RUNNING:
                    break
                next_t += period
                self.context.clock.sleep_until(next_t)
        except KeyboardInterrupt:
            self._fail("quit", "interrupted")
            self._safe_stop()
            self._finish()
            self._record()
        finally:
            self._safe_stop()
        return self.summary()

    def _finish(self) -> None:
        """The tree has left RUNNING (the base is already stopped): note the time and, on
        the simulator, measure at rest. Once per run."""
        if self.end_time is not None:
            return
        self.end_time = self.context.clock.now()
        self._at_rest()

    def _at_rest(self) -> None:
        """Simulator only: once the robot has stopped moving, measure how far from the true
        goal node it stands and how far off the heading it meant to have (the last trace
        record carries it)."""
        if self.settle is None:
            return
        pose = self.settle()
        goal = self.mission.goal
        gx, gy = self.tape_node(goal.node)
        want = self._tape_heading(goal.node, float(goal.heading) if goal.heading is not None
                                  else self.nav.heading)
        d = (pose.phi_deg - want + 180.0) % 360.0 - 180.0
        self.final_truth = {"final_error_mm": _round(math.hypot(pose.x - gx, pose.y - gy), 1),
                            "final_heading_error_deg": _round(d, 2)}
        self.rest = {"t": _round(self.context.clock.now() - self.start_time, 3),
                     "truth": [_round(pose.x), _round(pose.y)],
                     "truth_phi_deg": _round(pose.phi_deg)}

    def _tape_heading(self, node: str, want: float) -> float:
        """The direction of the tape really laid at `node` nearest the compass heading
        `want` (the grid's nodes are not exactly where the file says); `want` without one."""
        grid = self.mission.grid
        x0, y0 = grid.position(node)
        tx, ty = self.tape_node(node)
        best, best_d = want, 45.0
        for e in grid.out_edges(node):
            x1, y1 = grid.position(e.dst)
            ux, uy = self.tape_node(e.dst)
            nominal = math.degrees(math.atan2(y1 - y0, x1 - x0))
            true = math.degrees(math.atan2(uy - ty, ux - tx))
            for flip in (0.0, 180.0):
                d = abs((nominal + flip - want + 180.0) % 360.0 - 180.0)
                if d < best_d:
                    best, best_d = true + flip, d
        return best

    def step(self) -> Status:
        """One tick: sense, tick, enforce the safe stop, trace, notify observers."""
        ctx = self.context
        ctx.events = []
        try:
            self._sense()
            self.tree.tick()
            self.status = self.tree.root.status
            if self.outcome.reason is None and self.status == Status.RUNNING:
                elapsed = ctx.clock.now() - self.start_time
                if elapsed > self.mission.executive.max_time_s:
                    self._fail("timeout", f"mission still running after {elapsed:.0f} s")
        except GridbtError as exc:
            self._fail(str(exc), type(exc).__name__)
        except Exception as exc:  # noqa: BLE001 - any escape must stop the robot
            self.error = "".join(traceback.format_exception(exc)).strip()
            self._fail(f"error: {type(exc).__name__}: {exc}", self.error)
        if self.status != Status.RUNNING or self.outcome.reason is not None:
            self._safe_stop()
        self.ticks += 1
        self._measure()
        if self.status != Status.RUNNING:
            self._finish()
        self._record()
        for observer in self.observers:
            observer(self)
        return self.status

    def _sense(self) -> None:
        sensors = self.sensors = self.context.base.read()
        if sensors.bumper and not self._bumper:
            self.contacts += 1
        self._bumper = sensors.bumper
        self.bb.set(SENSORS, sensors)
        self.bb.set(FRAME, self.context.camera.grab())

    def _fail(self, reason: str, detail: str | None = None) -> None:
        self.outcome.set(reason, detail)
        self.context.event("failure", reason=reason)
        self.status = Status.FAILURE
        if self.tree.root.status == Status.RUNNING:
            try:
                self.tree.interrupt()
            except Exception as exc:  # noqa: BLE001 - a broken terminate must not hide why
                self.context.event("interrupt failed", error=f"{type(exc).__name__}: {exc}")

    def _safe_stop(self) -> None:
        """Zero velocity; a failing base must not hide the original reason."""
        try:
            self.context.stop()
        except Exception as exc:  # noqa: BLE001
            self.context.event("stop failed", error=str(exc))

    # ----- measurements and trace ------------------------------------------------------
    def position_at(self, t: float) -> tuple[float, float] | None:
        """Where the robot was (truth in sim, else odometry) at clock time t."""
        path = self.path if self.truth is not None else self.odom_path
        if not path:
            return None
        import bisect

        i = min(bisect.bisect_left(self.times, t), len(path) - 1)
        return path[i]

    def _measure(self) -> None:
        ctx = self.context
        self.times.append(ctx.clock.now())
        v = self.sensors.velocity if self.sensors is not None else None
        self.speed_mm_s.append(math.hypot(v.vx, v.vy) if v is not None else math.nan)
        self.setpoint_mm_s.append(math.hypot(ctx.setpoint.vx, ctx.setpoint.vy))
        obs = self.line
        self.line_offset_mm.append(obs.offset_mm if obs is not None and not obs.lost
                                   and obs.offset_mm is not None else math.nan)
        if self.sensors is not None:
            o = self.sensors.odometry
            self.odom_path.append((o.x, o.y))
        if self.truth is None:
            self.cross_track_at.append(math.nan)
            return
        pose = self.truth()
        self.path.append((pose.x, pose.y))
        self.truth_phi_deg = pose.phi_deg
        edge = self.nav.edge
        d = math.nan
        if edge is not None and self.status == Status.RUNNING:
            d = point_line_distance((pose.x, pose.y), self.tape_node(edge[0]),
                                    self.tape_node(edge[1]))
            self.cross_track.append(d)
        self.cross_track_at.append(d)

    def active_name(self) -> str | None:
        """Name of the behaviour that is running now (the tree's tip)."""
        tip = self.tree.root.tip()
        return tip.name if tip is not None else None

    @property
    def line(self) -> LineObservation | None:
        """The line observation a behaviour last acted on (blackboard `line`)."""
        obs: LineObservation | None = self.bb.get(LINE)
        return obs

    @property
    def blocked_edges(self) -> list[tuple[str, str]]:
        """Edges blocked in this run that exist on the grid, sorted."""
        return self.mission.grid.with_blocked(self.bb.get(BLOCKED)).blocked

    def _record(self) -> None:
        ctx = self.context
        self.event_log.extend(ctx.events)
        now = self.end_time if self.end_time is not None else ctx.clock.now()
        rec: dict[str, Any] = {
            "t": _round(now - self.start_time, 3),
            "tick": self.ticks,
            "status": self.status.name,
            "active": self.active_name(),
            "setpoint": [_round(ctx.setpoint.vx), _round(ctx.setpoint.vy),
                         _round(ctx.setpoint.omega)],
            "node": self.nav.node,
            "edge": list(self.nav.edge) if self.nav.edge else None,
        }
        s = self.sensors
        if s is not None:
            rec["sensors"] = {
                "odom": [_round(s.odometry.x), _round(s.odometry.y), _round(s.odometry.phi_deg)],
                "vel": [_round(s.velocity.vx), _round(s.velocity.vy), _round(s.velocity.omega)],
                "bumper": s.bumper,
                "battery_v": _round(s.battery_v, 3),
                "min_distance_m": _round(min(s.distances_m), 3) if s.distances_m else None,
            }
        if self.truth is not None and self.path:
            rec["truth"] = [_round(self.path[-1][0]), _round(self.path[-1][1])]
            if self.truth_phi_deg is not None:
                rec["truth_phi_deg"] = _round(self.truth_phi_deg)
        obs = self.line
        if obs is not None:
            rec["line"] = {
                "lost": obs.lost,
                "offset_mm": None if obs.offset_mm is None else _round(obs.offset_mm),
                "heading_deg": None if obs.heading_deg is None else _round(obs.heading_deg),
                "crossing": obs.crossing_seen,
                "quality": _round(obs.quality, 3),
                "points_px": [[_round(u), _round(v)] for u, v in obs.points_px],
                "stamp": None if obs.stamp is None else _round(obs.stamp - self.start_time, 4),
            }
        if ctx.events:
            rec["events"] = ctx.events
        if self.status != Status.RUNNING:
            rec["reason"] = self.outcome.reason
            if self.error:
                rec["error"] = self.error
        if self.final_truth:     # the last record: ground truth once at rest
            rec.update(self.final_truth)
            rec["rest"] = self.rest
        rec.update(self.tree_trace.keys(self.tree.root))
        if self.record is None:
            rec["map"] = map_info(self.mission, "truth" if self.truth is not None else "odometry")
        self.record = rec
        if self.trace is None:
            return
        self.trace.write(json.dumps(rec) + "\n")
        self.trace.flush()

    # ----- summary ---------------------------------------------------------------------
    def summary(self) -> Summary:
        ok = self.status == Status.SUCCESS
        plan = self.bb.get(PLAN)
        motions = self.bb.get(MOTIONS) or []
        path = self.path if self.truth is not None else self.odom_path
        distance = sum(math.dist(a, b) for a, b in zip(path, path[1:]))
        ct = self.cross_track
        rms = math.sqrt(sum(d * d for d in ct) / len(ct)) if ct else None
        heading = None
        if self.truth is not None:
            heading = self.truth().phi_deg % 360.0
        elif self.sensors is not None:
            heading = self.sensors.odometry.phi_deg % 360.0
        return Summary(
            status="SUCCESS" if ok else "FAILURE",
            reason=None if ok else (self.outcome.reason or "failed"),
            route=list(plan.route) if plan is not None else [],
            motions=[m.kind for m in motions],
            time_s=_round((self.end_time if self.end_time is not None
                           else self.context.clock.now()) - self.start_time, 3),
            distance_mm=_round(distance, 1),
            cross_track_rms_mm=None if rms is None else _round(rms, 2),
            cross_track_max_mm=None if not ct else _round(max(ct), 2),
            replans=int(self.bb.get(REPLANS)),
            ticks=self.ticks,
            final_node=self.nav.node if self.nav.edge is None else None,
            final_heading_deg=None if heading is None else _round(heading, 2),
            extra={"detail": None if ok else self.outcome.detail,
                   "blocked_edges": [list(e) for e in self.blocked_edges],
                   "contacts": self.contacts,
                   "arrival": self.nav.arrival.how if self.nav.arrival is not None else None,
                   **self.final_truth},
        )


class OperatorScript:
    """Operator commands at given mission times, e.g. [(4.0, "pause"), (14.0, "resume")].

    A tick observer: the scripted twin of the keys in the live display (used by tests and
    demos). Commands: pause, resume, toggle, quit.
    """

    def __init__(self, steps: list[tuple[float, str]]) -> None:
        for _, cmd in steps:
            if cmd not in ("pause", "resume", "toggle", "quit"):
                raise ValueError(f"unknown operator command {cmd!r}")
        self.steps = sorted(steps)

    def __call__(self, ex: Executive) -> None:
        t = ex.context.clock.now() - ex.start_time
        while self.steps and self.steps[0][0] <= t:
            _, cmd = self.steps.pop(0)
            getattr(ex.context.operator, cmd)()


def open_trace(path: str | Path | None) -> IO[str] | None:
    """Open the JSONL trace for writing (line by line, flushed as it goes)."""
    if path is None:
        return None
    try:
        return open(path, "w", encoding="utf-8", buffering=1)
    except OSError as exc:
        from gridbt.errors import InputError
        raise InputError(f"--trace {path}: cannot write: {exc.strerror}") from None
