"""The tick loop: sense, tick the tree, enforce the safe stop, trace, display, summarise.

The one end path lives here. Whatever ends a mission — the tree leaving RUNNING, a guard
(even during the final turn at the goal), the time limit, a signal, an exception anywhere
in a tick (sensing, a behaviour, the ground-truth probe, the trace, an observer such as
the live display) — ends it the same way, in this order:

1. the reason is set (the first one wins) and the status is FAILURE: a mission with a
   reason never succeeds;
2. the tree is stopped (`root.stop(INVALID)`, so every running behaviour's terminate()
   runs; py_trees' `BehaviourTree.interrupt()` only sets a flag);
3. the base is commanded to zero;
4. the end record is written (zero set-point, the reason); when the failure came after
   this tick's record was written (an observer), the end record is a tick of its own;
5. the observers see it, and the summary says the same as the end record.
"""

from __future__ import annotations

import json
import math
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from py_trees.common import Status

from gridbt.bt.context import (
    FRAME,
    RUN_KEYS,
    SENSORS,
    Progress,
    RobotContext,
    first_values,
)
from gridbt.bt.guards import arrival_unsure
from gridbt.errors import GridbtError
from gridbt.executive.record import TickRecords
from gridbt.executive.state import _round
from gridbt.executive.summary import RunSummaries, Summary
from gridbt.hw.interfaces import Pose
from gridbt.mission.loading import Mission
from gridbt.telemetry.trace import walk

if TYPE_CHECKING:
    from gridbt.bt.tree import MissionTree


#: A tick observer: called after every tick with the executive (live display, tests).
Observer = Callable[["Executive"], None]


class Interrupted(KeyboardInterrupt):
    """Raised by a signal handler to break out of a blocking call; the executive ends the
    mission with `reason` through the one end path."""

    def __init__(self, reason: str = "quit") -> None:
        super().__init__(reason)
        self.reason = reason


def point_line_distance(p: tuple[float, float], a: tuple[float, float],
                        b: tuple[float, float]) -> float:
    """Distance from p to the infinite line through a and b (mm)."""
    (ax, ay), (bx, by), (px, py) = a, b, p
    dx, dy = bx - ax, by - ay
    norm = math.hypot(dx, dy)
    if norm == 0:
        return math.hypot(px - ax, py - ay)
    return abs(dx * (py - ay) - dy * (px - ax)) / norm


class Executive(TickRecords, RunSummaries):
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
        super().__init__(mission, tree, context, trace, truth, tape_node, settle)
        self.observers = list(observers or [])

    # ----- set-up ----------------------------------------------------------------------
    def setup(self) -> None:
        """Give every key of this run its first value and hand the context to every behaviour.

        Whatever an earlier run left on the blackboard is overwritten here: the run starts
        from the mission alone (no blocked edges, no progress, no re-plans).
        """
        first = first_values(self.nav, self.outcome, Progress(
            tuple(s.node for s in self.mission.destinations)))
        for key in RUN_KEYS:
            self.bb.set(key, first[key])
        self.mtree.context = self.context
        self.tree.setup(context=self.context)
        self.start_time = self.context.clock.now()
        self.context.t0 = self.start_time

    # ----- the loop --------------------------------------------------------------------
    def run(self) -> Summary:
        """Tick at the mission's rate until the mission ends (module doc: the end path)."""
        self.setup()
        period = 1.0 / self.mission.executive.tick_hz
        next_t = self.start_time
        try:
            while not self.finished:
                self.step()
                if self.finished:
                    break
                next_t += period
                self.context.clock.sleep_until(next_t)
        except KeyboardInterrupt as exc:  # a repeated signal broke a blocking call
            self._end_tick(getattr(exc, "reason", "quit"), "interrupted")
        except Exception as exc:  # noqa: BLE001 - outside a tick (the clock): still one end
            self._end_tick(*self._error(exc))
        finally:
            self._safe_stop()
        return self.summary()

    def _finish(self) -> None:
        """The tree has left RUNNING (the base is already stopped): note the time and, on
        the simulator, measure at rest. Once per run."""
        if self.end_time is not None:
            return
        self.end_time = self.context.clock.now()
        try:
            self._at_rest()
        except Exception as exc:  # noqa: BLE001 - a probe that fails: no figures, same end
            self.context.event("ground truth failed", error=f"{type(exc).__name__}: {exc}")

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

    def post_event(self, kind: str, **data: Any) -> None:
        """Record an event from another thread (the control channel): it goes into the
        next tick's record, stamped with the mission time it was posted at."""
        t = round(self.context.clock.now() - self.start_time, 4)
        self.inbox.append({"event": kind, "t": t, **data})

    def request_end(self, reason: str, detail: str | None = None) -> None:
        """End the mission at the next tick with `reason` (what a signal handler calls)."""
        if self.end_request is None:
            self.end_request = (reason, detail)

    def step(self) -> Status:
        """One tick: sense, tick, end the mission if it ends, trace, notify observers."""
        if self.finished:
            return self.status
        self.context.events = []
        while self.inbox:
            self.context.events.append(self.inbox.popleft())
        try:
            self._sense()
            self.tree.tick()
            self.status = self.tree.root.status
            if self.outcome.reason is None and self.status == Status.RUNNING:
                self._check_limits()
        except GridbtError as exc:
            self._fail(str(exc), type(exc).__name__)
        except Exception as exc:  # noqa: BLE001 - any escape must stop the robot
            self._fail(*self._error(exc))
        self._settle()
        self._close_tick()
        return self.status

    def _check_limits(self) -> None:
        """The time limit, and an end asked for from outside (a signal)."""
        elapsed = self.context.clock.now() - self.start_time
        if self.end_request is not None:
            self._fail(*self.end_request)
        elif elapsed > self.mission.executive.max_time_s:
            self._fail("timeout", f"mission still running after {elapsed:.0f} s")

    def _error(self, exc: BaseException, where: str | None = None) -> tuple[str, str]:
        """(reason, detail) for an exception that escaped: its type and message, and the
        traceback (kept for the trace's end record)."""
        self.error = "".join(traceback.format_exception(exc)).strip()
        if isinstance(exc, GridbtError):
            return (f"{where}: {exc}" if where else str(exc)), self.error
        return f"error: {where + ': ' if where else ''}{type(exc).__name__}: {exc}", self.error

    def _sense(self) -> None:
        sensors = self.sensors = self.context.base.read()
        if sensors.bumper and not self._bumper:
            self.contacts += 1
        self._bumper = sensors.bumper
        SENSORS.write(self.bb, sensors)
        FRAME.write(self.bb, self.context.camera.grab())

    def _fail(self, reason: str, detail: str | None = None) -> None:
        """The mission fails with `reason` (unless an earlier reason stands)."""
        if self.outcome.reason is None:
            self.context.event("failure", reason=reason)
        self.outcome.set(reason, detail)
        self.status = Status.FAILURE

    def _settle(self) -> None:
        """Does the mission end in this tick? Then end it here: a reason means FAILURE (a
        guard that fired at the goal too), the tree is stopped and the base gets zero."""
        if self.ending:
            return
        if self.outcome.reason is None and self.status == Status.RUNNING:
            return
        self.ending = True
        if self.outcome.reason is not None or self.status != Status.SUCCESS:
            unsure = arrival_unsure(self.nav) if self.outcome.reason is None else None
            if unsure is not None:
                self._fail("arrival unsure", unsure)
            elif self.outcome.reason is None:
                self._fail("failed", "the tree failed without naming a reason")
            self.status = Status.FAILURE
        self._stop_tree()
        self._safe_stop()

    def _end_here(self, reason: str, detail: str | None = None) -> None:
        """End the mission now, from wherever in the tick it is."""
        if not self.ending:
            self._fail(reason, detail)
            self._settle()

    def _end_tick(self, reason: str, detail: str | None = None) -> None:
        """End the mission in a tick of its own (nothing sensed or ticked): after a failure
        that came once this tick's record was out, or an interrupt between ticks."""
        if self.finished:
            return
        if self.context.events is self._recorded_events:  # in the last record already
            self.context.events = []
        self._end_here(reason, detail)
        self._close_tick()

    def _stop_tree(self) -> None:
        """Stop every behaviour still running, so that its terminate() runs; a terminate
        that raises is recorded and the others are still stopped."""
        nodes = [node for node, _, _ in walk(self.tree.root)]
        if not any(n.status == Status.RUNNING for n in nodes):
            return
        try:
            self.tree.root.stop(Status.INVALID)
            return
        except Exception as exc:  # noqa: BLE001 - a broken terminate must not hide why
            self.context.event("stop failed", error=f"{type(exc).__name__}: {exc}")
        for node in reversed(nodes):  # every child before its parent
            if node.status != Status.INVALID:
                try:
                    node.stop(Status.INVALID)
                except Exception as exc:  # noqa: BLE001
                    self.context.event("stop failed", behaviour=node.name,
                                       error=f"{type(exc).__name__}: {exc}")
                    node.status = Status.INVALID

    def _safe_stop(self) -> None:
        """Zero velocity; a failing base must not hide the original reason."""
        try:
            self.context.stop()
        except Exception as exc:  # noqa: BLE001
            self.context.event("stop failed", error=str(exc))

    def _close_tick(self) -> None:
        """Measure, write the record, notify the observers. A failure in any of them ends
        the mission: before the record, the record is the end record; after it (an
        observer), the end comes in a record of its own."""
        try:
            self._measure()
        except Exception as exc:  # noqa: BLE001 - a measurement that cannot be taken
            self._end_here(*self._error(exc, "measuring"))
        if self.nav.node != self.nodes_reached[-1]:
            self.nodes_reached.append(self.nav.node)
        if self.status != Status.RUNNING:
            self._finish()
        self._record()
        ended = self.status != Status.RUNNING
        if ended:
            self.finished = True
        failure: tuple[str, str] | None = None
        for observer in self.observers:
            try:
                observer(self)
            except Exception as exc:  # noqa: BLE001 - a display must not keep the robot going
                name = getattr(observer, "__name__", type(observer).__name__)
                self.event_log.append({"event": "observer failed", "observer": name,
                                       "error": f"{type(exc).__name__}: {exc}",
                                       "t": round(self.context.clock.now() - self.start_time, 4)})
                if failure is None:
                    failure = self._error(exc, f"observer {name}")
        if failure is not None and not ended:
            self._end_tick(*failure)

    def _trace_broke(self, exc: Exception) -> None:
        """The trace cannot be written (disk full): the mission ends with `trace write
        failed`, after the stop; nothing more is written to it."""
        self._trace_failed = True
        detail = f"{type(exc).__name__}: {exc}"
        if self.ending:
            self.event_log.append({"event": "trace write failed", "error": detail,
                                   "t": round(self.context.clock.now() - self.start_time, 4)})
            return
        n = len(self.context.events)
        self._end_here("trace write failed", detail)
        self.event_log.extend(self.context.events[n:])
        old = self.record
        if old is not None:  # the end record, for the observers, with what the lost one had
            try:
                new = self._build_record()
            except Exception:  # noqa: BLE001 - the plain keys will do
                new = self._plain_record()
            for key in ("tree", "tree_added", "tree_removed", "map"):
                if key in old and key not in new:
                    new[key] = old[key]
            if "changes" in old:
                new["changes"] = {**old["changes"], **new.get("changes", {})}
            self.record = new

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
        """This tick's figures, appended together so that the series stay aligned. The
        ground-truth probe goes first: when it fails, the set-point sampled is the zero
        of the stop that follows."""
        ctx = self.context
        pose = None
        if self.truth is not None:
            try:
                pose = self.truth()
            except Exception as exc:  # noqa: BLE001 - the probe failing ends the mission
                self._end_here(*self._error(exc, "ground truth"))
        v = self.sensors.velocity if self.sensors is not None else None
        obs = self.line
        d = math.nan
        edge = self.nav.edge
        if pose is not None and edge is not None and self.status == Status.RUNNING:
            d = point_line_distance((pose.x, pose.y), self.tape_node(edge[0]),
                                    self.tape_node(edge[1]))
        self.times.append(ctx.clock.now())
        self.speed_mm_s.append(math.hypot(v.vx, v.vy) if v is not None else math.nan)
        self.setpoint_mm_s.append(math.hypot(ctx.setpoint.vx, ctx.setpoint.vy))
        self.line_offset_mm.append(obs.offset_mm if obs is not None and not obs.lost
                                   and obs.offset_mm is not None else math.nan)
        if self.sensors is not None:
            o = self.sensors.odometry
            self.odom_path.append((o.x, o.y))
        self.cross_track_at.append(d)
        if pose is not None:
            self.path.append((pose.x, pose.y))
            self.truth_phi_deg = pose.phi_deg
            if not math.isnan(d):
                self.cross_track.append(d)

    def _note_arrivals(self) -> None:
        """Measure the robot at each stop reached this tick ("stop reached" events)."""
        for ev in self.context.events:
            if ev.get("event") != "stop reached":
                continue
            number = int(ev["stop"])
            stop = self.mission.destinations[number - 1]
            pose = self.truth() if self.truth is not None else (
                self.sensors.odometry if self.sensors is not None else None)
            arrival: dict[str, Any] = {"stop": number, "node": stop.node,
                                       "arrived_s": _round(ev["t"] - self.start_time, 3)}
            if pose is not None:
                nx, ny = self.tape_node(stop.node)
                arrival["error_mm"] = _round(math.hypot(pose.x - nx, pose.y - ny), 1)
                if stop.heading is not None:
                    err = (pose.phi_deg - stop.heading + 180.0) % 360.0 - 180.0
                    arrival["heading_error_deg"] = _round(err, 2)
                arrival["measured_by"] = "truth" if self.truth is not None else "odometry"
            self.arrivals.append(arrival)

    def _record(self) -> None:
        """This tick's record: built (recorders read `self.record`) and written to the trace.
        A record that cannot be built ends the mission with a plain end record instead; one
        that cannot be written ends it with `trace write failed`."""
        self.ticks += 1
        self.event_log.extend(self.context.events)
        self._recorded_events = self.context.events
        self._note_arrivals()
        try:
            self.record = self._build_record()
        except Exception as exc:  # noqa: BLE001 - a record that cannot be built is a bug
            self._end_here(*self._error(exc, "trace record"))
            self.record = self._plain_record()
        if self.trace is None or self._trace_failed:
            return
        try:
            self.trace.write(json.dumps(self.record, default=str) + "\n")
            self.trace.flush()
        except Exception as exc:  # noqa: BLE001 - disk full, a closed file, ...
            self._trace_broke(exc)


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
