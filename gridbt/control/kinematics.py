"""Omni-wheel kinematics of the Robotino (wheel radius 40 mm, gear 16:1, 2000 ticks per
motor revolution) and odometry into a world pose.

Robot frame: x forward, y left (mm), omega counter-clockwise (deg/s). Wheels at 60°, 180°
and 300° drive tangentially, counter-clockwise positive; motor speeds are in rpm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gridbt.config.schema import doc
from gridbt.hw.interfaces import Pose


@dataclass(frozen=True)
class OmniGeometry:
    """Wheel and gear constants; older firmware used a 125 mm base radius."""

    wheel_radius_mm: float = doc("wheel radius, mm", 40.0, gt=0)
    base_radius_mm: float = doc("robot centre to wheel, mm", 132.0, gt=0)
    gear: float = doc("motor revolutions per wheel revolution", 16.0, gt=0)
    ticks_per_rev: float = doc("encoder ticks per motor revolution", 2000.0, gt=0)
    wheel_angles_deg: tuple[float, float, float] = doc(
        "wheel positions around the base, deg from forward", (60.0, 180.0, 300.0))

    @property
    def rpm_per_m_s(self) -> float:
        """k = 60·gear/(2π·r): motor rpm per m/s at the wheel rim (≈ 3819.7)."""
        return 60.0 * self.gear / (2.0 * math.pi * self.wheel_radius_mm / 1000.0)

    def matrix(self) -> np.ndarray:
        """3×3 map from (vx m/s, vy m/s, omega rad/s) to motor rpm."""
        rows = []
        for a in np.radians(self.wheel_angles_deg):
            rows.append([-math.sin(a), math.cos(a), self.base_radius_mm / 1000.0])
        result: np.ndarray = np.array(rows) * self.rpm_per_m_s
        return result


DEFAULT_GEOMETRY = OmniGeometry()


def _matrices(geom: OmniGeometry) -> tuple[np.ndarray, np.ndarray]:
    m = geom.matrix()
    return m, np.linalg.inv(m)


_DEFAULT_MATS = _matrices(DEFAULT_GEOMETRY)


def _mats(geom: OmniGeometry) -> tuple[np.ndarray, np.ndarray]:
    return _DEFAULT_MATS if geom == DEFAULT_GEOMETRY else _matrices(geom)


def wheel_rpm(
    vx_mm_s: float, vy_mm_s: float, omega_deg_s: float, geom: OmniGeometry = DEFAULT_GEOMETRY
) -> tuple[float, float, float]:
    """Robot velocity → motor speeds (rpm): m_i = (d_i·(vx, vy) + rb·ω)·k."""
    m, _ = _mats(geom)
    v = np.array([vx_mm_s / 1000.0, vy_mm_s / 1000.0, math.radians(omega_deg_s)])
    r = m @ v
    return float(r[0]), float(r[1]), float(r[2])


def robot_velocity(
    m0: float, m1: float, m2: float, geom: OmniGeometry = DEFAULT_GEOMETRY
) -> tuple[float, float, float]:
    """Motor speeds (rpm) → robot velocity (vx, vy mm/s, omega deg/s)."""
    _, inv = _mats(geom)
    vx, vy, w = inv @ np.array([m0, m1, m2], dtype=float)
    return float(vx * 1000.0), float(vy * 1000.0), float(math.degrees(w))


def integrate_pose(pose: Pose, dx_mm: float, dy_mm: float, dphi_deg: float) -> Pose:
    """Apply a robot-frame displacement to a world pose (midpoint heading for the arc)."""
    mid = math.radians(pose.phi_deg + dphi_deg / 2.0)
    c, s = math.cos(mid), math.sin(mid)
    return Pose(
        pose.x + c * dx_mm - s * dy_mm,
        pose.y + s * dx_mm + c * dy_mm,
        pose.phi_deg + dphi_deg,
    )


@dataclass
class Odometry:
    """Dead reckoning from encoder positions (ticks) or from measured velocity."""

    geom: OmniGeometry = DEFAULT_GEOMETRY
    pose: Pose = field(default_factory=Pose)
    _last_ticks: tuple[int, int, int] | None = None

    def reset(self, pose: Pose) -> None:
        """Start again from `pose` (the next tick reading becomes the reference)."""
        self.pose = pose
        self._last_ticks = None

    def update_ticks(self, ticks: tuple[int, int, int]) -> Pose:
        """Integrate the change in the three encoder positions since the last call."""
        if self._last_ticks is None:
            self._last_ticks = ticks
            return self.pose
        d = np.array(ticks, dtype=float) - np.array(self._last_ticks, dtype=float)
        self._last_ticks = ticks
        motor_rev = d / self.geom.ticks_per_rev
        # revolutions = rpm × minutes, so revolutions × 60 through the inverse is a displacement.
        r0, r1, r2 = (float(v) for v in motor_rev * 60.0)
        dx, dy, dphi = robot_velocity(r0, r1, r2, geom=self.geom)
        self.pose = integrate_pose(self.pose, dx, dy, dphi)
        return self.pose

    def update_velocity(self, vx: float, vy: float, omega: float, dt: float) -> Pose:
        """Integrate a robot-frame velocity (mm/s, deg/s) over dt seconds."""
        self.pose = integrate_pose(self.pose, vx * dt, vy * dt, omega * dt)
        return self.pose
