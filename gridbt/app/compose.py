"""The composition root: the one module that knows both the Mission and the adapters.

It builds the simulator or the hardware from the mission's own sections (`sim:`,
`hardware:`, `calibration:`) plus plain values (grid, start pose, camera model), and
hands the tree a RobotContext. Nothing below it (tree, behaviours, skills, control,
adapters) imports `gridbt.mission.loading` together with an adapter.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from gridbt.bt.context import Operator, RobotContext
from gridbt.control.line_follower import lookahead_warning
from gridbt.errors import ConfigError
from gridbt.hw.interfaces import Pose
from gridbt.hw.sim.simulator import Simulator
from gridbt.mission.loading import Mission
from gridbt.perception.camera import CameraModel, load_camera_model


def start_pose(mission: Mission) -> Pose:
    """The mission's start node and heading as a world pose (odometry starts there)."""
    x, y = mission.grid.position(mission.start.node)
    return Pose(x, y, mission.start.heading)


def camera_model(mission: Mission) -> CameraModel:
    """The mission's calibration file, or the lab camera."""
    return load_camera_model(mission.calibration)


def make_simulator(mission: Mission, realtime: bool = False) -> Simulator:
    """A simulator for a mission: its grid's tape, start pose, calibration, `sim:` section
    and `obstacles:`."""
    return Simulator(mission.sim, mission.grid, start_pose(mission), camera_model(mission),
                     realtime=realtime, extra_obstacles=list(mission.obstacles))


def sim_warnings(mission: Mission) -> list[str]:
    """Warnings about running this mission on the simulator: a lookahead below the stable
    minimum for its speed, velocity lag and camera latency."""
    control, cfg = mission.control, mission.sim
    latency = cfg.camera.latency_ms / 1000.0
    # without compensation the line is also held for a frame period (≈ the latency)
    latency_eff = latency * 1.5 if not control.latency_compensation else latency
    msg = lookahead_warning(control, cfg.body.tau_s, latency_eff, 1.0 / mission.executive.tick_hz)
    return [msg] if msg else []


@dataclass
class Robot:
    """An opened robot: the context behaviours use, ground truth when simulated (the true
    pose, the true node positions, and `settle`: run on until the robot is at rest), how
    to close it, and warnings to print before the run."""

    context: RobotContext
    close: Callable[[], None]
    truth: Callable[[], Pose] | None = None
    tape_node: Callable[[str], tuple[float, float]] | None = None
    settle: Callable[[], Pose] | None = None
    warnings: list[str] = field(default_factory=list)


def open_robot(mission: Mission, operator: Operator | None = None,
               realtime: bool = False, floor: tuple[Any, int, int] | None = None) -> Robot:
    """The simulator (`robot: sim`) or the hardware the mission's `hardware:` section names.

    `floor` (simulator only): (shared table, this robot's slot, robots on the floor) puts
    the simulator on a floor shared with other robots (`gridbt.hw.sim.floor`)."""
    operator = operator or Operator()
    if mission.robot == "sim":
        sim = make_simulator(mission, realtime=realtime)
        if floor is not None:
            from gridbt.hw.sim.floor import join_floor

            join_floor(sim, *floor)
        ctx = RobotContext(base=sim.base, camera=sim.camera, clock=sim.clock, operator=operator,
                           camera_model=sim.camera_model)
        return Robot(ctx, close=sim.close, truth=sim.true_pose, tape_node=sim.node_position,
                     settle=sim.settle, warnings=sim_warnings(mission))
    from gridbt.hw.factory import open_hardware

    model = camera_model(mission)
    names: dict[str, Any] = {"calibration_name": str(mission.calibration)} \
        if mission.calibration else {}
    try:
        hw = open_hardware(mission.hardware, start_pose=start_pose(mission),
                           camera_resolution=model.resolution,
                           control_hz=mission.executive.tick_hz, **names)
    except ConfigError as exc:  # the resolution does not match the calibration
        raise (exc.with_source(str(mission.source)) if mission.source else exc) from None
    ctx = RobotContext(base=hw.base, camera=hw.camera, clock=hw.clock, operator=operator,
                       camera_model=model)
    return Robot(ctx, close=hw.close)
