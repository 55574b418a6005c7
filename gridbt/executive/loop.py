"""The tick loop: sense, tick the tree, enforce the safe stop, record, tell the observers.

After each tick the observers get its `TickRecord` (record.py), read-only; the simulator's
ground truth is scored by one of them (`GroundTruth`, scoring.py), which sees the record
first and adds its keys to the trace record. The loop itself measures nothing true.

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

import dataclasses
import json
import math
import traceback
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from py_trees.common import Status

from gridbt.bt.context import (
    FRAME,
    RUN_KEYS,
    SENSORS,
    Operator,
    Progress,
    RobotContext,
    first_values,
)
from gridbt.bt.guards import arrival_unsure
from gridbt.errors import GridbtError
from gridbt.executive.record import Observer, TickRecord
from gridbt.executive.scoring import GroundTruth
from gridbt.executive.state import _round
from gridbt.executive.summary import RunSummaries, Summary
from gridbt.executive.ticks import RecordMaker
from gridbt.mission.loading import Mission
from gridbt.telemetry.trace import walk

if TYPE_CHECKING:
    from gridbt.bt.tree import MissionTree


class Interrupted(KeyboardInterrupt):
    """Raised by a signal handler to break out of a blocking call; the executive ends the
    mission with `reason` through the one end path."""

    def __init__(self, reason: str = "quit") -> None:
        super().__init__(reason)
        self.reason = reason


class Executive(RecordMaker, RunSummaries):
    """Runs a mission tree against a RobotContext until it leaves RUNNING."""

    def __init__(
        self,
        mission: Mission,
        tree: MissionTree,
        context: RobotContext,
        trace: IO[str] | None = None,
        observers: list[Observer] | None = None,
        ground_truth: GroundTruth | None = None,
    ) -> None:
        super().__init__(mission, tree, context, trace, ground_truth)
        self.observers = list(observers or [])
        #: this tick's record (built whether or not a trace is written; what observers get)
        self.record: TickRecord | None = None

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
        """The tree has left RUNNING (the base is already stopped): note the time. Once."""
        if self.end_time is None:
            self.end_time = self.context.clock.now()

    def request_end(self, reason: str, detail: str | None = None) -> None:
        """End the mission at the next tick with `reason` (what a signal handler calls)."""
        if self.end_request is None:
            self.end_request = (reason, detail)

    def step(self) -> Status:
        """One tick: sense, tick, end the mission if it ends, trace, notify observers."""
        if self.finished:
            return self.status
        self.context.events = []
        now = round(self.context.clock.now() - self.start_time, 4)
        for kind, data in self.context.operator.take_notes():  # the control channel's
            self.context.events.append({"event": kind, "t": now, **data})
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
        record = self._record()
        ended = self.status != Status.RUNNING
        if ended:
            self.finished = True
        failure: tuple[str, str] | None = None
        for observer in self.observers:
            try:
                observer(self.record if self.record is not None else record)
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
        if self.record is not None:  # the end record, for the observers, with what the lost
            old = self.record.trace  # one had
            try:
                new = self._build_record()
            except Exception:  # noqa: BLE001 - the plain keys will do
                new = self._plain_record()
            for key in ("tree", "tree_added", "tree_removed", "map", "truth", "truth_phi_deg"):
                if key in old and key not in new:
                    new[key] = old[key]
            if "changes" in old:
                new["changes"] = {**old["changes"], **new.get("changes", {})}
            self.record = dataclasses.replace(self._tick_record(new), truth=self.record.truth,
                                              tape=self.record.tape)

    # ----- measurements and trace ------------------------------------------------------
    def position_at(self, t: float) -> tuple[float, float] | None:
        """Where the robot was (truth in sim, else odometry) at clock time t."""
        gt = self.ground_truth
        path = gt.path if gt is not None else self.odom_path
        if not path:
            return None
        import bisect

        i = min(bisect.bisect_left(self.times, t), len(path) - 1)
        return path[i]

    def _measure(self) -> None:
        """This tick's figures, appended together so that the series stay aligned."""
        ctx = self.context
        v = self.sensors.velocity if self.sensors is not None else None
        obs = self.line
        self.times.append(ctx.clock.now())
        self.speed_mm_s.append(math.hypot(v.vx, v.vy) if v is not None else math.nan)
        self.setpoint_mm_s.append(math.hypot(ctx.setpoint.vx, ctx.setpoint.vy))
        self.line_offset_mm.append(obs.offset_mm if obs is not None and not obs.lost
                                   and obs.offset_mm is not None else math.nan)
        if self.sensors is not None:
            o = self.sensors.odometry
            self.odom_path.append((o.x, o.y))

    def _note_arrivals(self) -> None:
        """Note each stop reached this tick ("stop reached" events): when, and (without
        ground truth) how far from the node odometry says the robot stood."""
        for ev in self.context.events:
            if ev.get("event") != "stop reached":
                continue
            number = int(ev["stop"])
            stop = self.mission.destinations[number - 1]
            arrival: dict[str, Any] = {"stop": number, "node": stop.node,
                                       "arrived_s": _round(ev["t"] - self.start_time, 3)}
            pose = self.sensors.odometry if self.sensors is not None else None
            if pose is not None and self.ground_truth is None:
                nx, ny = self.mission.grid.position(stop.node)
                arrival["error_mm"] = _round(math.hypot(pose.x - nx, pose.y - ny), 1)
                if stop.heading is not None:
                    err = (pose.phi_deg - stop.heading + 180.0) % 360.0 - 180.0
                    arrival["heading_error_deg"] = _round(err, 2)
                arrival["measured_by"] = "odometry"
            self.arrivals.append(arrival)

    def _record(self) -> TickRecord:
        """This tick's records: built (the observers get `self.record`), scored against
        ground truth and written to the trace. A record that cannot be built ends the
        mission with a plain end record instead; a ground-truth probe that fails ends it
        (the end record then has no truth); a trace that cannot be written ends it with
        `trace write failed`."""
        self.ticks += 1
        self.event_log.extend(self.context.events)
        self._recorded_events = self.context.events
        self._note_arrivals()
        try:
            trace = self._build_record()
            record = self._tick_record(trace)
        except Exception as exc:  # noqa: BLE001 - a record that cannot be built is a bug
            self._end_here(*self._error(exc, "trace record"))
            trace = self._plain_record()
            record = self._tick_record(trace)
        self.record = record = self._scored(record, trace)
        if self.trace is None or self._trace_failed:
            return record
        try:
            self.trace.write(json.dumps(dict(record.trace), default=str) + "\n")
            self.trace.flush()
        except Exception as exc:  # noqa: BLE001 - disk full, a closed file, ...
            self._trace_broke(exc)
        return self.record if self.record is not None else record

    def _scored(self, record: TickRecord, trace: dict[str, Any]) -> TickRecord:
        """The record as the ground-truth scorer saw it (its keys added to the trace
        record); without a scorer, the record. A probe that fails while the mission runs
        ends it (the end record, unscored, instead); at the end it is an event."""
        if self.status != Status.RUNNING:
            self._finish()         # the mission's time ends before the robot settles
        gt = self.ground_truth
        if gt is None or self._truth_failed:
            return record
        try:
            pose, keys = gt.score(record)
        except Exception as exc:  # noqa: BLE001 - the probe failing ends the mission
            self._truth_failed = True
            n = len(self.context.events)
            if self.ending:
                self.context.event("ground truth failed", error=f"{type(exc).__name__}: {exc}")
                self.event_log.extend(self.context.events[n:])
                trace.setdefault("events", self.context.events)
                return self._tick_record(trace)
            self._end_here(*self._error(exc, "ground truth"))
            self.event_log.extend(self.context.events[n:])
            try:
                trace = self._build_record()
            except Exception:  # noqa: BLE001 - the plain keys will do
                trace = self._plain_record()
            return self._tick_record(trace)
        trace.update(keys)
        return dataclasses.replace(record, truth=pose, tape=gt.tape)


class OperatorScript:
    """Operator commands at given mission times, e.g. [(4.0, "pause"), (14.0, "resume")].

    A tick observer: the scripted twin of the keys in the live display (used by tests and
    demos). Commands: pause, resume, toggle, quit.
    """

    def __init__(self, steps: list[tuple[float, str]], operator: Operator | None = None) -> None:
        for _, cmd in steps:
            if cmd not in ("pause", "resume", "toggle", "quit"):
                raise ValueError(f"unknown operator command {cmd!r}")
        self.steps = sorted(steps)
        #: whom the commands go to (`run_mission` gives a script without one the run's)
        self.operator = operator

    def __call__(self, rec: TickRecord) -> None:
        if self.operator is None:
            raise ValueError("OperatorScript has no operator (give it the run's)")
        while self.steps and self.steps[0][0] <= rec.t:
            _, cmd = self.steps.pop(0)
            getattr(self.operator, cmd)()


def open_trace(path: str | Path | None) -> IO[str] | None:
    """Open the JSONL trace for writing (line by line, flushed as it goes)."""
    if path is None:
        return None
    try:
        return open(path, "w", encoding="utf-8", buffering=1)
    except OSError as exc:
        from gridbt.errors import InputError
        raise InputError(f"--trace {path}: cannot write: {exc.strerror}") from None
