"""Wire a mission to a robot (simulator or hardware), run it, and write the plot.

This is what `gridbt run` calls; tests call it too, with an Operator script.
"""

from __future__ import annotations

import contextlib
import signal
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

from gridbt.behaviours.context import Operator, RobotContext
from gridbt.executive import Executive, Observer, Summary, open_trace
from gridbt.hw.interfaces import Pose
from gridbt.mission import Mission
from gridbt.tree import build_tree, planner_for


@dataclass
class Robot:
    """An opened robot: the context behaviours use, optional ground truth, how to close it."""

    context: RobotContext
    truth: Callable[[], Pose] | None = None
    tape_node: Callable[[str], tuple[float, float]] | None = None
    close: Callable[[], None] = lambda: None
    sim: Any = None


def open_robot(mission: Mission, operator: Operator | None = None, realtime: bool = False) -> Robot:
    """The simulator (default) or the hardware the mission's `hardware:` section names."""
    operator = operator or Operator()
    if mission.robot == "sim":
        from gridbt.hw.sim import make_sim

        sim = make_sim(mission, realtime=realtime)
        ctx = RobotContext(base=sim.base, camera=sim.camera, clock=sim.clock, operator=operator,
                           camera_model=sim.camera_model)
        return Robot(ctx, truth=sim.true_pose, tape_node=sim.node_position, close=sim.close,
                     sim=sim)
    from gridbt.hw.factory import open_hardware
    from gridbt.hw.sim import load_camera_model

    model = load_camera_model(mission.calibration)
    x, y = mission.grid.position(mission.start.node)
    hw = open_hardware(mission.hardware, start_pose=Pose(x, y, float(mission.start.heading or 0.0)),
                       camera_resolution=tuple(model.resolution),
                       calibration_name=str(mission.calibration or "the built-in lab calibration"))
    ctx = RobotContext(base=hw.base, camera=hw.camera, clock=hw.clock, operator=operator,
                       camera_model=model)
    return Robot(ctx, close=hw.close)


@contextlib.contextmanager
def sigint_quits(operator: Operator) -> Iterator[None]:
    """The first Ctrl-C asks the tree to quit (a clean safe stop); a second one interrupts."""
    if sys.platform == "win32" or signal.getsignal(signal.SIGINT) is None:
        yield
        return
    try:
        previous = signal.getsignal(signal.SIGINT)

        def handler(signum, frame):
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
    # anything moves; an unreachable goal is the tree's to report
    planner_for(mission)(mission.start.node, mission.start.heading)
    trace = open_trace(options.trace)
    robot = open_robot(mission, operator, realtime=options.realtime)
    for warning in getattr(robot.sim, "warnings", None) or []:
        print(f"gridbt: warning: {warning}", file=sys.stderr)
    try:
        tree = build_tree(mission)
        ex = Executive(mission, tree, robot.context, trace=trace, truth=robot.truth,
                       tape_node=robot.tape_node, observers=options.observers)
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
        mission.grid, routes, ex.path if truth else ex.odom_path, ex.event_log, xy,
        title=f"{mission.name}: {ex.status.name}"
        + (f" ({ex.outcome.reason})" if ex.outcome.reason else ""),
        driven_label="driven (ground truth)" if truth else "driven (odometry)",
        obstacles=list(getattr(mission, "obstacles", None) or []),
        last_abandoned=ex.outcome.reason == "no route", start=mission.start.node,
        goal=mission.goal.node, timeline=timeline, start_time=t0)
