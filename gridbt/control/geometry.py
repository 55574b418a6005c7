"""Geometry of the line follower: angles, lines through tape points, frames, the
odometry history that moves old observations into the present.

Conventions (robot frame, ROS REP 103): x forward, y left, mm; angles counter-clockwise,
degrees at every interface, radians only inside formulas.

- `heading_deg` of a line: the angle of the line's forward direction in the robot frame;
  positive when the tape bends to the robot's left (the robot must turn left, ω > 0).
- `offset_mm` of a line: the signed distance from the robot centre to the line, positive
  when the line lies to the robot's left (the robot must move left, vy > 0).

Pure pursuit in these terms (Ollero & Heredia's x is our offset, their heading error φ is
minus our line heading): the goal point at distance L on the line has robot-frame lateral
coordinate  g_y = e·cosθ + sqrt(L² − e²)·sinθ,  and the arc through it has curvature
γ = 2·g_y / L² = 2/L²·(e·cosθ − sqrt(L² − e²)·sin(−θ)),  positive = turn left, ω = v·γ.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from gridbt.hw.interfaces import Pose
from gridbt.perception.observation import LineObservation


def wrap_deg(a: float) -> float:
    """An angle in degrees wrapped to (−180, 180]."""
    a = math.fmod(a, 360.0)
    if a <= -180.0:
        a += 360.0
    elif a > 180.0:
        a -= 360.0
    return a


def line_geometry(p1: tuple[float, float], p2: tuple[float, float]) -> tuple[float, float]:
    """Heading error (deg) and signed offset (mm) of the line through two robot-frame points.

    The line A·x + B·y + C = 0 with A = y2 − y1, B = x1 − x2, C = x2·y1 − x1·y2 gives
    offset = C / sqrt(A² + B²) (the original's formula), positive = line to the left; the
    heading is the angle of the direction p1 → p2, taken forward (|heading| ≤ 90°).
    """
    x1, y1 = float(p1[0]), float(p1[1])
    x2, y2 = float(p2[0]), float(p2[1])
    if x2 < x1 or (x2 == x1 and y2 < y1):
        x1, y1, x2, y2 = x2, y2, x1, y1
    a, b, c = y2 - y1, x1 - x2, x2 * y1 - x1 * y2
    norm = math.hypot(a, b)
    if norm == 0.0:
        raise ValueError("line_geometry needs two distinct points")
    return math.degrees(math.atan2(y2 - y1, x2 - x1)), c / norm


def fit_line(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares line through N ≥ 2 points: (centroid, unit direction pointing +x)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) < 2:
        raise ValueError("fit_line needs at least two points")
    c = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - c)
    d = vt[0]
    if d[0] < 0 or (d[0] == 0 and d[1] < 0):
        d = -d
    return c, d / np.linalg.norm(d)


def line_params(point: np.ndarray, direction: np.ndarray) -> tuple[float, float]:
    """Heading error (deg) and offset (mm) of a robot-frame line given as point + direction."""
    d = np.asarray(direction, dtype=float)
    if d[0] < 0:
        d = -d
    p = np.asarray(point, dtype=float)
    return line_geometry((p[0], p[1]), (p[0] + 100.0 * d[0], p[1] + 100.0 * d[1]))


def pure_pursuit_curvature(offset_mm: float, heading_deg: float, lookahead_mm: float) -> float:
    """γ = 2/L²·(e·cosθ + sqrt(L² − e²)·sinθ) in 1/mm; positive turns left (see module doc).

    When the line is farther than L (|e| > L) the goal point is the nearest point of the
    line's circle of reach, i.e. e is clamped to ±L.
    """
    L = float(lookahead_mm)
    e = max(-L, min(L, float(offset_mm)))
    th = math.radians(heading_deg)
    return 2.0 / (L * L) * (e * math.cos(th) + math.sqrt(L * L - e * e) * math.sin(th))


def pose_to_world(pose: Pose, points: np.ndarray) -> np.ndarray:
    """Robot-frame points (N,2) seen from `pose` → world (odometry) frame."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    a = math.radians(pose.phi_deg)
    c, s = math.cos(a), math.sin(a)
    return np.column_stack([pose.x + c * pts[:, 0] - s * pts[:, 1],
                            pose.y + s * pts[:, 0] + c * pts[:, 1]])


def world_to_pose(pose: Pose, points: np.ndarray) -> np.ndarray:
    """World (odometry) points (N,2) → robot frame of `pose`."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2) - (pose.x, pose.y)
    a = math.radians(pose.phi_deg)
    c, s = math.cos(a), math.sin(a)
    return np.column_stack([c * pts[:, 0] + s * pts[:, 1], -s * pts[:, 0] + c * pts[:, 1]])


def to_current(points: np.ndarray, pose_then: Pose, pose_now: Pose) -> np.ndarray:
    """Move robot-frame points seen at `pose_then` into the robot frame at `pose_now`."""
    return world_to_pose(pose_now, pose_to_world(pose_then, points))


def interpolate_pose(a: Pose, b: Pose, f: float) -> Pose:
    """Pose a fraction f of the way from a to b (heading along the shorter arc)."""
    dphi = wrap_deg(b.phi_deg - a.phi_deg)
    return Pose(a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), a.phi_deg + f * dphi)


class OdometryHistory:
    """Recent (time, odometry pose) samples for moving old observations into the present."""

    def __init__(self, horizon_s: float = 3.0) -> None:
        self.horizon_s = horizon_s
        self._t: deque[float] = deque()
        self._p: deque[Pose] = deque()

    def add(self, t: float, pose: Pose) -> None:
        """Record the odometry pose at time t (times must not go backwards)."""
        if self._t and t < self._t[-1]:
            raise ValueError(f"odometry history: time went backwards ({t} < {self._t[-1]})")
        if self._t and t == self._t[-1]:
            self._p[-1] = pose
        else:
            self._t.append(t)
            self._p.append(pose)
        while len(self._t) > 2 and self._t[1] < t - self.horizon_s:
            self._t.popleft()
            self._p.popleft()

    def clear(self) -> None:
        """Forget every sample (e.g. after the odometry was reset)."""
        self._t.clear()
        self._p.clear()

    def __len__(self) -> int:
        return len(self._t)

    @property
    def oldest_t(self) -> float | None:
        """The time of the oldest sample, or None."""
        return self._t[0] if self._t else None

    @property
    def latest(self) -> tuple[float, Pose] | None:
        """The newest sample, or None."""
        return (self._t[-1], self._p[-1]) if self._t else None

    def at(self, t: float) -> Pose | None:
        """Odometry pose at time t, interpolated; clamped to the oldest/newest sample."""
        if not self._t:
            return None
        ts = self._t
        if t <= ts[0]:
            return self._p[0]
        if t >= ts[-1]:
            return self._p[-1]
        i = int(np.searchsorted(np.fromiter(ts, float, len(ts)), t))
        t0, t1 = ts[i - 1], ts[i]
        return interpolate_pose(self._p[i - 1], self._p[i], (t - t0) / (t1 - t0))


# ----- observations ------------------------------------------------------------------------
def observation_points(obs: LineObservation | None) -> np.ndarray | None:
    """The robot-frame tape points (N,2) of a line observation, or None when it has none."""
    if obs is None or obs.lost or obs.points_mm is None:
        return None
    pts = np.asarray(obs.points_mm, dtype=float).reshape(-1, 2)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    return pts if len(pts) >= 2 else None


def observation_crossing_mm(obs: LineObservation | None) -> float | None:
    """Distance ahead (robot x, mm) of a crossing tape in the observation, or None."""
    if obs is None or obs.crossing_distance_mm is None:
        return None
    return float(obs.crossing_distance_mm)
