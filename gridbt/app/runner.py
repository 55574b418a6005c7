"""Run a mission on a robot (simulator or hardware, opened by `gridbt.app.compose`) and write
the plot.

This is what `gridbt run` calls; tests and benchmarks call it too, with observers (an
Operator script, a scorer).
"""

from __future__ import annotations

import contextlib
import dataclasses
import signal
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from types import FrameType
from typing import IO, Any

from gridbt.app.compose import make_simulator, open_robot
from gridbt.app.start_check import check_start, start_from_marker
from gridbt.bt.context import Operator
from gridbt.bt.tree import build_tree
from gridbt.executive.loop import (
    Executive,
    Interrupted,
    Observer,
    OperatorScript,
    Summary,
    open_trace,
)
from gridbt.mission.legs import Leg, plan_mission
from gridbt.mission.loading import Mission, StartPose, heading_name
from gridbt.telemetry.outputs import warn_output

__all__ = ["RunOptions", "check_route", "make_simulator", "open_robot", "run_mission",
           "signals_end", "signals_held"]

_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")


class _Held:
    """What `signals_held` keeps: the handlers found before it, and whether a run has begun
    (before it a signal interrupts the command; after it, signals are taken as already
    answered: the mission has ended and its summary is on its way)."""

    def __init__(self) -> None:
        self.previous: dict[int, Any] = {}
        self.run_begun = False
        self.interrupted = False

    def handler(self, signum: int, frame: FrameType | None) -> None:
        if self.run_begun or self.interrupted:
            return
        self.interrupted = True  # once: a second signal must not break the clean-up
        raise KeyboardInterrupt(signal.Signals(signum).name)


#: the `signals_held` in force (the main thread's command), if any
_held: list[_Held] = []


@contextlib.contextmanager
def signals_held(ignore_after: bool = False) -> Iterator[None]:
    """Keep SIGINT, SIGTERM and SIGHUP in gridbt's hands for a whole command (`gridbt run`:
    loading, the run, the plot, the summary), not only while the executive ticks.

    Before the run, the first signal interrupts the command (exit 1, nothing moved); while
    the run ticks `signals_end` handles them; once the run has ended they are ignored, so
    that no rhythm of signals kills the process between the end of the mission and its
    summary. The previous handlers come back when the block is left; with `ignore_after`
    (the process ends with the command: `gridbt run` from the shell) the signals stay
    ignored instead, so that one landing between the summary and the exit changes nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = _Held()
    for name in _SIGNALS:
        signum = getattr(signal, name, None)
        if signum is None:
            continue
        old = signal.getsignal(signum)
        if old is None:  # installed outside Python: leave it alone
            continue
        held.previous[signum] = old
        signal.signal(signum, held.handler)
    _held.append(held)
    try:
        yield
    finally:
        _held.remove(held)
        for signum, old in held.previous.items():
            signal.signal(signum, signal.SIG_IGN if ignore_after else old)


@contextlib.contextmanager
def signals_end(operator: Operator, ex: Executive) -> Iterator[None]:
    """Signals end the mission through the executive's one end path (tree stopped, zero,
    end record, summary; `gridbt run` exits 1):

    - SIGINT (Ctrl-C): the first asks the tree to quit, as the `q` key does (reason
      `quit`); a second ends the mission at the next tick whatever the tree is doing;
    - SIGTERM, SIGHUP: end the mission at the next tick (reason `terminated`);
    - one more while that end is still waiting for its tick (a call that blocks) raises
      `Interrupted` to break out of the call; the executive then ends the mission.

    Once the end path has begun, signals are ignored until the run is closed (the robot
    is stopped by then); inside `signals_held` they stay ignored until the command is
    done, else the previous handlers come back. Outside the main thread the handlers stay
    as they are.
    """
    wanted = [getattr(signal, n) for n in _SIGNALS if hasattr(signal, n)]
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        if ex.ending or ex.finished:
            return
        if signum == signal.SIGINT and not operator.quit_requested and ex.end_request is None:
            operator.quit()
            return
        if ex.end_request is None:
            ex.request_end("quit" if signum == signal.SIGINT else "terminated",
                           signal.Signals(signum).name)
            return
        raise Interrupted(ex.end_request[0])

    previous: dict[int, Any] = {}
    held = _held[-1] if _held else None
    if held is not None:
        held.run_begun = True
    try:
        for signum in wanted:
            old = signal.getsignal(signum)
            if old is None:  # installed outside Python: leave it alone
                continue
            previous[signum] = old
            signal.signal(signum, handler)
        yield
    finally:
        for signum, old in previous.items():
            # within signals_held its handler (now ignoring) stays until the summary
            signal.signal(signum, held.handler if held is not None else old)


@dataclass
class RunOptions:
    """Options of one run (the `gridbt run` flags)."""

    trace: str | None = None
    plot: str | None = None
    realtime: bool = False
    observers: list[Observer] = field(default_factory=list)
    operator: Operator | None = None
    #: keys added to the trace's first record (the control socket's path)
    first_record: dict[str, Any] = field(default_factory=dict)
    #: lines printed (stderr, after the robot's warnings) once the robot is open
    notes: list[str] = field(default_factory=list)
    #: the route as `check_route` planned it already (else the run plans it, once)
    planned: Planned | None = None


@dataclass(frozen=True)
class Planned:
    """What a run plans before the robot moves, once: the mission with its stops in visit
    order (`order: best` resolved) and each leg as planned from where the previous one
    arrives (the tree takes each leg's first plan from here)."""

    mission: Mission
    legs: list[Leg]


def check_route(mission: Mission) -> Planned:
    """Plan every leg once: bad input in the route (a diagonal edge, a heading off the
    compass, stops that cannot be ordered) on any leg is an InputError (exit 2) before
    anything moves; an unreachable goal is the tree's to report."""
    ordered, legs = plan_mission(mission, ties=False)
    return Planned(ordered, legs)


def run_mission(mission: Mission, options: RunOptions | None = None) -> tuple[Summary, Executive]:
    """Run a mission to its end; the robot is closed (and stopped) whatever happens."""
    options = options or RunOptions()
    operator = options.operator or Operator()
    planned = options.planned or check_route(mission)
    mission = planned.mission
    trace = open_trace(options.trace)
    try:
        robot = open_robot(mission, operator, realtime=options.realtime)
    except BaseException:
        _close_trace(trace)
        raise
    closed = False

    def close() -> None:
        nonlocal closed
        if closed:
            return
        closed = True
        try:
            robot.context.base.stop()
        except Exception:  # noqa: BLE001 - closing must go on
            pass
        robot.close()
        _close_trace(trace)

    try:
        for warning in robot.warnings:
            print(f"gridbt: warning: {warning}", file=sys.stderr)
        for note in options.notes:
            print(f"gridbt: {note}", file=sys.stderr, flush=True)
        first: dict[str, Any] = {}
        if mission.start.from_marker:
            # the marker under the camera says where the run starts (refused without one)
            mission, planned, first = _start_from_marker(mission, planned, robot)
        else:
            # markers on the floor that contradict the start: refused before anything moves
            check_start(mission.grid, mission.start.node, mission.start.heading,
                        robot.context.camera, robot.context.camera_model)
        tree = build_tree(mission, planned=planned.legs)
        observers = list(options.observers)
        if mission.robot == "sim" and mission.sim.operator_script:
            observers.insert(0, OperatorScript(list(mission.sim.operator_script)))
        ex = Executive(mission, tree, robot.context, trace=trace, truth=robot.truth,
                       tape_node=robot.tape_node, observers=observers,
                       settle=robot.settle)
        ex.first_info.update(options.first_record)
        ex.first_info.update(first)
        with signals_end(operator, ex):
            summary = ex.run()
            close()
    finally:
        close()
    if options.plot:
        try:
            write_plot(options.plot, mission, ex, robot.truth is not None)
        except Exception as exc:  # noqa: BLE001 - an output never loses the mission
            warn_output("--plot", options.plot, exc)
    return summary, ex


def _start_from_marker(mission: Mission, planned: Planned, robot: Any
                       ) -> tuple[Mission, Planned, dict[str, Any]]:
    """`start: {from_marker: true}`: the mission starting where the marker in view says
    (a new Mission: the loaded one is not changed), its route planned from there, and what
    the trace's first record says of it; an InputError when no marker says."""
    node, heading, fix = start_from_marker(mission.grid, robot.context.camera,
                                           robot.context.camera_model)
    given = mission.start
    record = {"start_from_marker": {
        "marker": fix.marker.id, "node": node, "heading_deg": heading,
        "pose": [round(fix.pose.x, 1), round(fix.pose.y, 1), round(fix.pose.phi_deg, 2)],
        "given": {"node": given.node, "heading_deg": given.heading}}}
    if (node, heading) == (given.node, given.heading % 360.0):
        return mission, planned, record
    print(f"gridbt: start: marker {fix.marker.id} (node {fix.marker.node}) puts the robot at "
          f"{node} facing {heading_name(heading)}, not {given.node} facing "
          f"{heading_name(given.heading)} as the "
          "mission's start says: starting from the marker's", file=sys.stderr, flush=True)
    mission = dataclasses.replace(mission, start=StartPose(node, heading, from_marker=True))
    return mission, check_route(mission), record


def _close_trace(trace: IO[str] | None) -> None:
    """Close the trace; a trace that cannot be flushed (disk full) has been reported by the
    executive already."""
    if trace is None:
        return
    try:
        trace.close()
    except OSError:
        pass


def write_plot(path: str, mission: Mission, ex: Executive, truth: bool) -> None:
    """The run's figure: routes planned (and abandoned), the path driven, events, timeline."""
    from gridbt.telemetry.plot import plot_run

    plot_run(path, run_picture(mission, ex, truth))


def run_picture(mission: Mission, ex: Executive, truth: bool) -> Any:
    """What the plot shows of a finished run, as plain values
    (a gridbt.telemetry.plot.RunPicture)."""
    from gridbt.telemetry.plot import RunPicture, Timeline

    t0 = ex.start_time
    xy = [ex.position_at(e["t"] + t0) for e in ex.event_log]  # events carry mission time
    routes = [list(r) for r in ex.mtree.routes] or [ex.summary().route]
    name, source = ("cross-track", "ground truth") if truth else ("line offset", "camera")
    timeline = Timeline([t - t0 for t in ex.times], ex.speed_mm_s, ex.setpoint_mm_s,
                        ex.cross_track_at if truth else ex.line_offset_mm, name, source)
    return RunPicture(
        mission.grid.with_blocked(ex.blocked_edges), routes,
        ex.path if truth else ex.odom_path, ex.event_log, xy,
        title=f"{mission.name}: {ex.status.name}"
        + (f" ({ex.outcome.reason})" if ex.outcome.reason else ""),
        driven_label="driven (ground truth)" if truth else "driven (odometry)",
        obstacles=list(mission.obstacles),
        last_abandoned=ex.outcome.reason == "no route", start=mission.start.node,
        goal=mission.goal.node, timeline=timeline,
        abandoned=ex.mtree.abandoned() if ex.mtree.routes else None,
        stops=[s.node for s in mission.stops])
