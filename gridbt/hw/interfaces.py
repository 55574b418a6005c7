"""The contracts between the executive and the hardware: Base, Camera, Clock and their data.

Units at these interfaces: mm, mm/s, degrees and deg/s; odometry is a world pose
(x east, y north, heading counter-clockwise from east). Adapters (sim, ea09, vapix)
implement the protocols; behaviours only ever see these types.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Pose:
    """A planar pose: x, y in mm, phi in degrees counter-clockwise from east."""

    x: float = 0.0
    y: float = 0.0
    phi_deg: float = 0.0


@dataclass(frozen=True)
class Velocity:
    """A robot-frame velocity: vx forward, vy left (mm/s), omega counter-clockwise (deg/s)."""

    vx: float = 0.0
    vy: float = 0.0
    omega: float = 0.0


@dataclass(frozen=True)
class SensorFrame:
    """One reading of the base's sensors, stamped with the Clock's time."""

    stamp: float
    odometry: Pose
    velocity: Velocity
    bumper: bool
    distances_m: tuple[float, ...]  # 9 IR sensors, sensor n at 40°·n from forward
    battery_v: float
    extra: dict = field(default_factory=dict)  # adapter-specific (currents, firmware, ...)


@dataclass(frozen=True)
class Frame:
    """One camera image: HxWx3 uint8 BGR; `stamp` is the capture time on the Clock."""

    image: np.ndarray
    stamp: float
    seq: int = 0


@runtime_checkable
class Clock(Protocol):
    """Monotonic seconds; the simulator owns a virtual one, hardware uses the wall clock."""

    def now(self) -> float: ...

    def sleep_until(self, t: float) -> None: ...


class WallClock:
    """The real monotonic clock."""

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        delay = t - time.monotonic()
        if delay > 0:
            time.sleep(delay)


@runtime_checkable
class Base(Protocol):
    """The robot base: sensors in, velocity set-points out."""

    def read(self) -> SensorFrame: ...

    def set_velocity(self, vx: float, vy: float, omega: float) -> None: ...

    def stop(self) -> None: ...

    def close(self) -> None: ...


@runtime_checkable
class DigitalOutputs(Protocol):
    """A base with switchable digital outputs (the Robotino's I/O board has 8, numbered 0-7)."""

    def set_output(self, n: int, on: bool) -> None: ...


@runtime_checkable
class Camera(Protocol):
    """A camera that returns the newest frame (may block for the capture latency)."""

    def grab(self) -> Frame: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class MotionLimits:
    """What the robot itself lets a command do: its own ramp and clamp (a Robotino 3/4's
    `controld3`: 400 mm/s², 800 mm/s, 180 deg/s², 180 deg/s). gridbt's motion stays within
    them, so a stop never asks for more deceleration than the robot will give."""

    accel_mm_s2: float
    speed_mm_s: float
    alpha_deg_s2: float
    omega_deg_s: float
