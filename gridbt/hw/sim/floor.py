"""Several simulated robots on one floor: each robot's true pose is written to a shared
table (a `multiprocessing` array, so robots may run in separate processes), and each
simulator sees the other robots as round bodies of their radius standing where the table
says: its IR sensors see them, and its body stops against them (a contact is a bumper
event, as with any obstacle). Nothing in the simulator itself changes: the other robots
are entries of its obstacle list, and its pose is written by a clock listener."""

from __future__ import annotations

import math
from typing import Any

from gridbt.hw.sim.settings import Obstacle

#: per robot in the table: x (mm), y (mm), heading (deg), present (1.0) or not (0.0)
SLOT = 4


def new_table(n: int, context: Any = None) -> Any:
    """A shared table for `n` robots (a lock-free array of doubles; one writer per slot)."""
    if context is None:
        import multiprocessing

        context = multiprocessing.get_context("spawn")
    return context.Array("d", SLOT * n, lock=False)


class OtherRobot:
    """Robot `slot` of the table as an obstacle: a cylinder of `radius_mm` at its pose
    (absent until the robot has written its pose)."""

    shape = "cylinder"
    size_mm = None
    appear_s = 0.0
    leave_s = None

    def __init__(self, table: Any, slot: int, radius_mm: float) -> None:
        self.table = table
        self.slot = slot
        self.radius_mm = float(radius_mm)

    @property
    def center_mm(self) -> tuple[float, float]:
        i = SLOT * self.slot
        return float(self.table[i]), float(self.table[i + 1])

    def active(self, t: float) -> bool:
        return bool(self.table[SLOT * self.slot + 3] > 0.5)

    def _shape(self) -> Obstacle:
        return Obstacle(shape="cylinder", center_mm=self.center_mm, radius_mm=self.radius_mm)

    def distance_mm(self, x: float, y: float) -> float:
        cx, cy = self.center_mm
        return math.hypot(x - cx, y - cy) - self.radius_mm

    def ray_mm(self, ox: float, oy: float, dx: float, dy: float) -> float:
        return self._shape().ray_mm(ox, oy, dx, dy)


def write_pose(table: Any, slot: int, x: float, y: float, phi_deg: float) -> None:
    i = SLOT * slot
    table[i], table[i + 1], table[i + 2], table[i + 3] = x, y, phi_deg, 1.0


def join_floor(sim: Any, table: Any, slot: int, count: int) -> None:
    """Put simulator `sim` on the floor as robot `slot` of `count`: it sees the others, and
    its true pose is written to the table now and whenever its clock moves."""
    radius = sim.config.body.radius_mm
    sim.obstacles.extend(OtherRobot(table, k, radius) for k in range(count) if k != slot)

    def publish(t: float) -> None:
        pose = sim.true_pose()
        write_pose(table, slot, pose.x, pose.y, pose.phi_deg)

    publish(0.0)
    sim.clock.attach(publish)
