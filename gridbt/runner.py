"""Run a mission on a robot (simulator or hardware, opened by `gridbt.compose`) and write
the plot.

This is what `gridbt run` calls; tests and benchmarks call it too, with observers (an
Operator script, a scorer).
"""

from __future__ import annotations

import contextlib
import signal
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from types import FrameType
from typing import Any

from gridbt.behaviours.context import Operator
from gridbt.compose import make_simulator, open_robot
from gridbt.executive import Executive, Observer, Summary, open_trace
from gridbt.mission import Mission
from gridbt.routing import plan_legs
from gridbt.tree import build_tree

__all__ = ["RunOptions", "make_simulator", "open_robot", "run_mission", "sigint_quits"]


@contextlib.contextmanager
def sigint_quits(operator: Operator) -> Iterator[None]:
    """The first Ctrl-C asks the tree to quit (a clean safe stop); a second one interrupts."""
    if sys.platform == "win32" or signal.getsignal(signal.SIGINT) is None:
        yield
        return
    try:
        previous = signal.getsignal(signal.SIGINT)

        def handler(signum: int, frame: FrameType | None) -> None:
            if operator.quit_requested:
                raise KeyboardInterrupt
            operator.quit()

        signal.signal(signal.SIGINT, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@dataclass
class RunOptions:
    """Options of one run (the `gridbt run` flags)."""

    trace: str | None = None
    plot: str | None = None
    realtime: bool = False
    observers: list[Observer] = field(default_factory=list)
    operator: Operator | None = None


def run_mission(mission: Mission, options: RunOptions | None = None) -> tuple[Summary, Executive]:
    """Run a mission to its end; the robot is closed (and stopped) whatever happens."""
    options = options or RunOptions()
    operator = options.operator or Operator()
    # bad input in the route (a diagonal edge, a heading off the compass) is exit 2 before
    # anything moves, on every leg; an unreachable goal is the tree's to report
    plan_legs(mission, ties=False)
    trace = open_trace(options.trace)
    robot = open_robot(mission, operator, realtime=options.realtime)
    for warning in robot.warnings:
        print(f"gridbt: warning: {warning}", file=sys.stderr)
    try:
        tree = build_tree(mission)
        ex = Executive(mission, tree, robot.context, trace=trace, truth=robot.truth,
                       tape_node=robot.tape_node, observers=options.observers,
                       settle=robot.settle)
        with sigint_quits(operator):
            summary = ex.run()
    finally:
        try:
            robot.context.base.stop()
        except Exception:  # noqa: BLE001 - closing must go on
            pass
        robot.close()
        if trace is not None:
            trace.close()
    if options.plot:
        write_plot(options.plot, mission, ex, robot.truth is not None)
    return summary, ex


def write_plot(path: str, mission: Mission, ex: Executive, truth: bool) -> None:
    """The run's figure: routes planned (and abandoned), the path driven, events, timeline."""
    from gridbt.plot import plot_run

    plot_run(path, run_picture(mission, ex, truth))


def run_picture(mission: Mission, ex: Executive, truth: bool) -> Any:
    """What the plot shows of a finished run, as plain values (a gridbt.plot.RunPicture)."""
    from gridbt.plot import RunPicture, Timeline

    xy = [ex.position_at(e["t"]) for e in ex.event_log]
    routes = [list(r) for r in ex.mtree.routes] or [ex.summary().route]
    t0 = ex.start_time
    timeline = Timeline([t - t0 for t in ex.times], ex.speed_mm_s, ex.setpoint_mm_s,
                        ex.cross_track_at if truth else ex.line_offset_mm,
                        "cross-track (ground truth)" if truth else "line offset (camera)")
    return RunPicture(
        mission.grid.with_blocked(ex.blocked_edges), routes,
        ex.path if truth else ex.odom_path, ex.event_log, xy,
        title=f"{mission.name}: {ex.status.name}"
        + (f" ({ex.outcome.reason})" if ex.outcome.reason else ""),
        driven_label="driven (ground truth)" if truth else "driven (odometry)",
        obstacles=list(mission.obstacles),
        last_abandoned=ex.outcome.reason == "no route", start=mission.start.node,
        goal=mission.goal.node, timeline=timeline, start_time=t0,
        abandoned=ex.mtree.abandoned() if ex.mtree.routes else None,
        stops=[s.node for s in mission.stops])
