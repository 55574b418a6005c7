"""Line-following and turn control: pure functions and small stateful controllers.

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

The controllers are driven tick by tick by the behaviour-tree skills; they never talk to
hardware. Latency compensation: a camera observation carries its capture stamp; its
floor points are moved into the current pose with the odometry poses recorded since then
(an `OdometryHistory`, shared between the controllers of one run).
"""

from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from gridbt.config.schema import doc
from gridbt.hw.interfaces import Pose, Velocity
from gridbt.perception.observation import LineObservation


@dataclass(frozen=True)
class ControlConfig:
    """Mission section `control:`; the `fastest` planner reads the same speeds.

    Defaults are set for a Robotino in the lab (about 1 m/s and 2 m/s² at its motors, a
    velocity response of ~0.1 s, omniwheels that slip beyond ~1.5 m/s² on a polished
    floor) and a camera that delivers a frame every ~0.23 s.
    """

    speed_mm_s: float = doc(
        "cruise speed along a straight run, mm/s. Default: 60 % of the Robotino's top speed; "
        "a frame every ~0.23 s still sees the tape every ~140 mm", 600.0, gt=0, le=2000)
    turn_speed_deg_s: float = doc("turn rate in place, deg/s (the Robotino turns at up to "
                                  "~180 deg/s without its wheels slipping)", 180.0, gt=0,
                                  le=720)
    lookahead_mm: float = doc("pure-pursuit lookahead distance L, mm", 450.0, gt=0, le=5000)
    accel_mm_s2: float = doc("forward/lateral acceleration limit, mm/s² (default: about half "
                             "of what the omniwheels hold on a polished floor)", 800.0, gt=0)
    decel_mm_s2: float = doc("braking used for the stop profile at the end of a run, mm/s²",
                             800.0, gt=0)
    turn_accel_deg_s2: float = doc("angular acceleration limit (turns and steering), deg/s² "
                                   "(default: with the lead for the body's lag the motors "
                                   "see ~640, below the ~650 deg/s² the wheels hold)", 500.0,
                                   gt=0)
    max_omega_deg_s: float = doc("steering rate limit while following the line, deg/s",
                                 90.0, gt=0)
    min_speed_mm_s: float = doc("creep speed near the end of an edge, mm/s", 20.0, gt=0)
    stop_margin_mm: float = doc("a run is done this far before its (re-localised) end, mm",
                                1.0, ge=0, le=200)
    body_lag_s: float = doc(
        "the base's velocity response time, s: the stop profile aims where the body will "
        "be this much later, and turns lead their rate by it (the Robotino's motor "
        "controllers: ~0.1 s)", 0.1, ge=0, le=2)
    frame_delay_ms: float = doc(
        "the exposure happens this long after a frame's stamp, ms: a snapshot driver stamps "
        "its request and the camera exposes at its next sensor frame (the lab's AXIS 207W: "
        "~40 ms); an MJPEG driver stamps the arrival (minus the latency)", 40.0,
        ge=-10000, le=2000)
    approach_speed_mm_s: float = doc(
        "at most this fast within approach_mm of a stop, mm/s: the last sightings of the "
        "crossing at the stop node are taken slowly (their error grows with speed × the "
        "stamp's error)", 300.0, gt=0)
    approach_mm: float = doc("the approach zone before a stop, mm (the camera sees a crossing "
                             "from ~600 mm to ~280 mm ahead)", 380.0, ge=0)
    arrive_tolerance_mm: float = doc(
        "at rest, further than this from the stop node (by the robot's own estimate) it "
        "creeps the rest of the way, mm", 12.0, gt=0)
    rest_speed_mm_s: float = doc("odometry speed below which the body counts as at rest, "
                                 "mm/s (8 mm/s: under a mm still to go with a 0.1 s lag)",
                                 8.0, gt=0)
    rest_timeout_s: float = doc("wait at most this long for the body to come to rest, s",
                                1.0, ge=0)
    fresh_frame_s: float = doc(
        "frames up to this old do not slow the robot, s; beyond it the speed falls as "
        "cruise / (1 + (age − fresh) / frame_age_half_s)", 0.6, gt=0)
    frame_age_half_s: float = doc("frame age beyond fresh_frame_s that halves the speed, s",
                                  0.5, gt=0)
    lateral_gain_per_s: float = doc("omni base: vy = gain·offset (0 turns it off), 1/s",
                                    2.0, ge=0, le=20)
    max_vy_mm_s: float = doc("limit of the lateral correction, mm/s", 80.0, ge=0)
    gate_deg: float = doc("a line seen more than this off the followed one is not taken "
                          "(something else red in view), deg", 12.0, gt=0)
    gate_mm: float = doc("…nor one more than this beside it at the robot, mm", 60.0, gt=0)
    heading_deadband_deg: float = doc("heading error below which speed is not reduced, deg",
                                      4.0, ge=0)
    heading_half_deg: float = doc("heading error beyond the deadband that halves speed, deg",
                                  15.0, gt=0)
    offset_deadband_mm: float = doc("offset below which speed is not reduced, mm", 15.0, ge=0)
    offset_half_mm: float = doc("offset beyond the deadband that halves speed, mm", 60.0, gt=0)
    latency_compensation: bool = doc("move observations into the current pose by odometry",
                                     True)
    history_s: float = doc("length of the odometry history used for compensation, s",
                           6.0, gt=0)
    max_obs_age_s: float = doc("without a new frame for this long the robot stops and waits, "
                               "s", 6.0, gt=0)
    raw_hold_s: float = doc("without compensation, an un-refreshed line steers this long, "
                            "then the robot drives straight, s", 0.6, gt=0)
    continuation_max_deg: float = doc("tape past the end node within this angle of the line "
                                      "counts as its straight continuation, deg", 15.0, ge=0,
                                      le=45)
    end_keep_margin_mm: float = doc("tape points closer than this to the end node (or past it, "
                                    "the next edge's tape) are not used for steering, mm",
                                    40.0, ge=0)
    look_ahead_mm: float = doc("how far ahead the camera's far look-ahead row sees, mm "
                               "(the end zone starts here)", 560.0, gt=0)
    relocalise_window_mm: float = doc("a crossing is accepted within this of the expected node",
                                      150.0, ge=0)
    relocalise_from_mm: float = doc(
        "crossings seen further ahead than this do not count, mm (a calibration's range "
        "error grows with the square of the distance: +35 mm at 600 mm for 1° of pitch)",
        600.0, ge=0)
    relocalise_last: int = doc("a node is placed by this many nearest crossings (weighted by "
                               "1/distance⁴)", 4, ge=1, le=50)
    turn_tolerance_deg: float = doc(
        "a rotation is complete within this of its target by odometry, deg (the wheels "
        "read their own turn to ~1 %: finer corrections chase the odometry's error)", 3.0,
        gt=0)
    min_turn_rate_deg_s: float = doc("creep rate at the end of a rotation, deg/s", 4.0, gt=0)
    turn_to_crossing: bool = doc(
        "turn onto the direction of the crossing tape seen on the way to the node (no stop "
        "to align), when it was seen within turn_crossing_max_deg of the nominal turn", True)
    turn_crossing_max_deg: float = doc(
        "largest difference between the crossing's direction and the nominal turn that is "
        "trusted, deg (nodes laid ±25 mm off put a 1 m edge ±1.5° off; beyond that the "
        "sightings are suspect and the turn aligns at rest instead)", 5.0, gt=0, le=45)
    align_after_turn: bool = doc(
        "without a crossing seen (or trusted), stop after the turn and rotate onto the tape "
        "seen ahead; off by default: the line follower aligns on the move, without the "
        "stop", False)
    align_tolerance_deg: float = doc("tape heading accepted as aligned after a turn, deg",
                                     1.0, gt=0)
    align_max_tries: int = doc("alignment corrections after a turn", 3, ge=0, le=20)
    align_timeout_s: float = doc("give up aligning (keep the odometry turn) after, s",
                                 2.5, gt=0)
    settle_s: float = doc("after a rotation, wait at least this long for the body to stop, s",
                          0.05, ge=0)
    settle_timeout_s: float = doc("…and at most this much longer for odometry to be at rest, s",
                                  1.0, ge=0)
    rest_rate_deg_s: float = doc("odometry rate below which the body counts as at rest, deg/s",
                                 2.0, gt=0)
    odometry_fixes: int = doc("rotations to correct what odometry says was turned (beyond "
                              "turn_tolerance_deg)", 1, ge=0, le=10)


# ----- geometry --------------------------------------------------------------------------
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


# ----- stability -----------------------------------------------------------------------------
def _mikhailov_stable(V: float, L: float, T: float, tau: float) -> bool:
    """All roots of s²(Ts+1) + (2V²/L²)(1 + L·s/V)·e^(−τs) in the left half plane?

    Mikhailov's criterion for this retarded quasi-polynomial of degree n: stable iff the
    argument of F(jω) grows by n·π/2 as ω runs from 0 to ∞.
    """
    n = 3 if T > 0 else 2
    k0, k1 = 2.0 * V * V / (L * L), 2.0 * V / L
    scale = max(k1, math.sqrt(k0), 1.0 / T if T > 0 else 0.0, 1e-9)
    w_max = 400.0 * scale
    step = min(0.02 / tau if tau > 0 else w_max, scale / 200.0)
    w = np.linspace(0.0, w_max, int(min(2_000_000, max(20_000, w_max / step))))
    s = 1j * w
    f = s * s * (T * s + 1.0) + (k0 + k1 * s) * np.exp(-tau * s)
    if np.min(np.abs(f)) < 1e-12 * max(1.0, k0):
        return False
    arg = np.unwrap(np.angle(f))
    return abs((arg[-1] - arg[0]) - n * math.pi / 2.0) < math.pi / 4.0


@functools.lru_cache(maxsize=256)
def min_stable_lookahead(v_mm_s: float, lag_s: float, delay_s: float) -> float:
    """Smallest pure-pursuit lookahead (mm) with a stable linearised loop (Ollero & Heredia).

    Model: lateral error y, heading φ: ẏ = V·φ, φ̇ = V·γ, first-order steering lag
    T·γ̇ + γ = γ_cmd(t − τ), linearised pure pursuit γ_cmd = −2/L²·(y + L·φ). The closed
    loop's characteristic function is s²(Ts + 1) + (2V²/L²)(1 + L·s/V)·e^(−τs); without delay
    Routh gives L > V·T (the paper's L/(V·T) ≥ 1); with delay the limit is found numerically
    (Mikhailov/Nyquist argument test, then bisection on L).
    """
    V, T, tau = float(v_mm_s), float(lag_s), float(delay_s)
    if V <= 0 or T < 0 or tau < 0:
        raise ValueError("min_stable_lookahead needs V > 0, T ≥ 0, τ ≥ 0")
    if T == 0 and tau == 0:
        return 0.0
    hi = max(V * (T + tau), 1.0)
    while not _mikhailov_stable(V, hi, T, tau):
        hi *= 2.0
        if hi > 1e9:
            raise ValueError("no stable lookahead found")
    lo = hi / 2.0
    while lo > 1e-6 and _mikhailov_stable(V, lo, T, tau):
        hi, lo = lo, lo / 2.0
    while hi - lo > max(1e-3, 1e-4 * hi):
        mid = 0.5 * (lo + hi)
        if _mikhailov_stable(V, mid, T, tau):
            hi = mid
        else:
            lo = mid
    return hi


def effective_delay_s(config: ControlConfig, latency_s: float, tick_s: float) -> float:
    """Loop delay the steering sees: the camera latency without compensation, else a tick."""
    return latency_s + tick_s / 2.0 if not config.latency_compensation else tick_s / 2.0


def lookahead_warning(
    config: ControlConfig, lag_s: float, latency_s: float, tick_s: float = 0.05
) -> str | None:
    """A one-line warning when the mission's lookahead is below the minimum stable one."""
    tau = effective_delay_s(config, latency_s, tick_s)
    need = min_stable_lookahead(config.speed_mm_s, lag_s, tau)
    if config.lookahead_mm >= need:
        return None
    return (f"control.lookahead_mm={config.lookahead_mm:g} is below the minimum stable "
            f"lookahead {need:.0f} mm at {config.speed_mm_s:g} mm/s (velocity lag "
            f"{lag_s * 1000:.0f} ms, loop delay {tau * 1000:.0f} ms)")


# ----- rate limiting -----------------------------------------------------------------------
def _toward(current: float, target: float, max_up: float, max_down: float | None = None
            ) -> float:
    """Move `current` toward `target` by at most `max_up` away from zero (speeding up) and
    `max_down` toward it (default: the same)."""
    down = max_up if max_down is None else max_down
    if abs(target) >= abs(current) and target * current >= 0:
        step = max_up
    else:
        step = down
    if target > current + step:
        return current + step
    if target < current - step:
        return current - step
    return target


def stop_speed(remaining_mm: float, decel_mm_s2: float, creep_mm_s: float) -> float:
    """Highest speed that can still brake to rest in `remaining_mm` (creep until there)."""
    if remaining_mm <= 0:
        return 0.0
    return max(creep_mm_s, math.sqrt(2.0 * decel_mm_s2 * remaining_mm))


def landing_speed(config: ControlConfig, remaining_mm: float, speed_mm_s: float,
                  tick_s: float = 0.0) -> float:
    """The set-point that lands the body on a stop `remaining_mm` ahead (mm/s).

    The body follows its set-point about `body_lag_s` late (and a set-point holds for a
    tick), so the profile brakes for where the body will be then (remaining − v·(lag +
    tick/2), v the body's speed); within `approach_mm` of the stop it is at most
    `approach_speed_mm_s` (the crossing at the stop is seen slowly), reached on the same
    braking. Zero once the stop (less `stop_margin_mm`) is reached.
    """
    cfg = config
    rem = remaining_mm - cfg.stop_margin_mm
    if rem <= 0:
        return 0.0
    lead = rem - max(speed_mm_s, 0.0) * (cfg.body_lag_s + tick_s / 2.0)
    v = math.sqrt(2.0 * cfg.decel_mm_s2 * max(lead, 0.0))
    v_app = math.sqrt(cfg.approach_speed_mm_s ** 2
                      + 2.0 * cfg.decel_mm_s2 * max(0.0, rem - cfg.approach_mm))
    return max(cfg.min_speed_mm_s, min(v, v_app))


def age_speed(config: ControlConfig, age_s: float | None) -> float:
    """The speed limit for the age of the newest frame: cruise while fresh, then falling
    smoothly (halved `frame_age_half_s` past `fresh_frame_s`, a third another half later…)."""
    cfg = config
    if age_s is None or age_s <= cfg.fresh_frame_s:
        return cfg.speed_mm_s
    return cfg.speed_mm_s / (1.0 + (age_s - cfg.fresh_frame_s) / cfg.frame_age_half_s)


def _single_row_lost(obs: LineObservation) -> bool:
    """A frame lost only because one look-ahead row has no tape (the other still has it)."""
    reason = getattr(obs, "reason", None) or ""
    return (obs.lost and obs.points_mm is not None and len(obs.points_mm) == 1
            and reason.startswith("no tape in row ") and " and " not in reason)


# ----- line following ----------------------------------------------------------------------
@dataclass(frozen=True)
class LineState:
    """What the line follower last used: for traces and the executive's guards."""

    heading_deg: float | None = None
    offset_mm: float | None = None
    curvature_per_mm: float = 0.0
    line_age_s: float | None = None
    lost: bool = False
    end_zone: bool = False   # the camera looks past the end node: no line need be seen


class LineFollower:
    """Pure pursuit on the latest tape observation, moved into the current odometry pose.

    Use: `reset(odom_pose, now)` at the start of a run (or on resume); on each new frame
    `observe(obs, stamp)`; every tick `command(odom_pose, now, remaining_mm)` → Velocity,
    where `remaining_mm` is the distance to the run's stop (None: no stop planned).

    The line is held in the odometry frame: between frames, while the tape is lost (a gap)
    and at the start of a run before any tape is in view (`hold_heading`: the line is the
    robot's own heading), the robot steers along the held line. A frame with tape in only
    one look-ahead row still gives the line's position (its direction is held). The
    exposure is taken `frame_delay_ms` after a frame's stamp.
    """

    def __init__(self, config: ControlConfig | None = None,
                 history: OdometryHistory | None = None) -> None:
        self.config = config or ControlConfig()
        self.history = history if history is not None else OdometryHistory(self.config.history_s)
        self.state = LineState()
        self._line_world: tuple[np.ndarray, np.ndarray] | None = None
        self._line_raw: tuple[np.ndarray, np.ndarray] | None = None
        self._line_stamp: float | None = None
        self._frame_stamp: float | None = None
        self._obs_lost = False
        self._gated = True
        self._last_now: float | None = None
        self._remaining: float | None = None
        self._v = self._vy = self._w = 0.0

    def reset(self, odom_pose: Pose | None = None, now: float | None = None,
              keep_line: bool = False) -> None:
        """Start (or resume) from rest: speeds ramp up again; optionally keep the last line."""
        self._v = self._vy = self._w = 0.0
        self._last_now = now
        if not keep_line:
            self._remaining = None
            self._line_world = self._line_raw = None
            self._line_stamp = None
            self._frame_stamp = None
            self._obs_lost = False
        if odom_pose is not None and now is not None:
            self.history.add(now, odom_pose)
        self.state = LineState()

    def hold_heading(self, odom_pose: Pose, now: float) -> None:
        """Until tape is seen, the line is the robot's own heading through its position (a
        run that starts where no tape is in view yet drives on odometry)."""
        a = math.radians(odom_pose.phi_deg)
        d = np.array([math.cos(a), math.sin(a)])
        self._line_world = (np.array([odom_pose.x, odom_pose.y]), d)
        self._line_raw = (np.zeros(2), np.array([1.0, 0.0]))
        self._line_stamp = now
        self.history.add(now, odom_pose)

    @property
    def speed_mm_s(self) -> float:
        """The forward speed commanded last."""
        return self._v

    @property
    def has_line(self) -> bool:
        """Is there a line to steer along (seen, held or the heading held at the start)?"""
        return self._line_world is not None or self._line_raw is not None

    @property
    def in_end_zone(self) -> bool:
        """The camera's look-ahead rows reach past the stop (a lost line is expected)."""
        return self._remaining is not None and self._remaining < self.config.look_ahead_mm

    def exposed_at(self, stamp: float) -> float:
        """The time a frame with this stamp was exposed."""
        return stamp + self.config.frame_delay_ms / 1000.0

    def note_frame(self, stamp: float) -> None:
        """A new frame arrived (with or without tape): its age sets the speed limit."""
        self._frame_stamp = stamp

    def observe(self, obs: LineObservation, stamp: float) -> bool:
        """Take a new line observation with this stamp; False when it has no line.

        Near the end of the run, points at or beyond the stop belong to the next edge's
        tape (which may run at another angle) and are not used as the line: with one
        point left only the offset is updated; with none, a straight continuation seen past
        the node (it starts at the node) gives the node's lateral position; else the line
        is held (on odometry).
        """
        self.note_frame(stamp)
        pts: np.ndarray | None
        if _single_row_lost(obs):
            assert obs.points_mm is not None
            pts = np.asarray(obs.points_mm, dtype=float).reshape(-1, 2)
        else:
            pts = observation_points(obs)
        if pts is None:
            self._obs_lost = True
            self._square_to_crossing(obs, self.history.at(self.exposed_at(stamp)))
            return False
        then = self.history.at(self.exposed_at(stamp))
        cfg = self.config
        if self._remaining is not None:
            rem = self._remaining
            latest = self.history.latest
            if then is not None and latest is not None:
                rem += math.hypot(latest[1].x - then.x, latest[1].y - then.y)
            near = pts[:, 0] < rem - cfg.end_keep_margin_mm
            beyond = pts[pts[:, 0] > rem + cfg.end_keep_margin_mm]
            pts = pts[near]
            if len(pts) == 0 and len(beyond) >= 2 and self._line_raw is not None:
                c2, d2 = fit_line(beyond)
                held = self._held_direction(then)
                if abs(math.degrees(math.atan2(held[0] * d2[1] - held[1] * d2[0],
                                               held @ d2))) <= cfg.continuation_max_deg:
                    x = max(rem, 0.0)
                    y = c2[1] + (x - c2[0]) * d2[1] / max(d2[0], 1e-9)
                    pts = np.array([[x, y]])
        self._obs_lost = False
        if len(pts) == 0:
            return True
        if len(pts) >= 2:
            c, d = fit_line(pts)
        elif self._line_raw is not None:
            c, d = pts[0], self._held_direction(then)
        else:
            return True
        if not self._plausible(c, d, then):
            self._obs_lost = True
            return False
        self._line_raw = (c, d)
        self._gated = True
        if then is not None:
            world = pose_to_world(then, np.vstack([c, c + d]))
            self._line_world = (world[0], world[1] - world[0])
        self._line_stamp = stamp
        return True

    def _square_to_crossing(self, obs: LineObservation, then: Pose | None) -> None:
        """With the line out of view (the end of a border edge) a crossing tape still shows
        which way the line runs: at right angles to it. Within `gate_deg` of the held line,
        the held line turns (about the robot's place on it) to be square to the crossing."""
        heading = getattr(obs, "crossing_heading_deg", None)
        if heading is None or then is None or self._line_world is None \
                or not self.config.latency_compensation:
            return
        p, dw = self._line_world
        held = math.degrees(math.atan2(dw[1], dw[0]))
        square = then.phi_deg + heading + 90.0
        diff = min((wrap_deg(square + k - held) for k in (0.0, 180.0)), key=abs)
        if abs(diff) > self.config.gate_deg / 2.0:
            return
        latest = self.history.latest
        here = np.array([latest[1].x, latest[1].y]) if latest is not None else p
        u = dw / max(float(np.linalg.norm(dw)), 1e-12)
        foot = p + u * float((here - p) @ u)            # the robot's place on the held line
        a = math.radians(held + diff)
        self._line_world = (foot, np.array([math.cos(a), math.sin(a)]) * float(np.linalg.norm(dw)))

    def _plausible(self, c: np.ndarray, d: np.ndarray, then: Pose | None) -> bool:
        """Is a line seen at pose `then` the tape being followed (near the held line)?

        The tape does not jump: a line more than `gate_deg` or `gate_mm` (at the robot)
        off the held one is something else in view (a red cable, a tile beside the tape)
        and is not taken. Without a held line (after a recovery sweep) anything is.
        """
        cfg = self.config
        if not self._gated or self._line_world is None or then is None \
                or not cfg.latency_compensation:
            return True
        p, dw = self._line_world
        held = world_to_pose(then, np.vstack([p, p + dw]))
        hd, ho = line_params(held[0], held[1] - held[0])
        nd, no = line_params(c, d)
        return abs(wrap_deg(nd - hd)) <= cfg.gate_deg and abs(no - ho) <= cfg.gate_mm

    def ungate(self) -> None:
        """Take the next line seen whatever it is (after a recovery sweep)."""
        self._gated = False

    def _held_direction(self, then: Pose | None) -> np.ndarray:
        """The tracked line's direction in the robot frame at pose `then` (unit vector)."""
        assert self._line_raw is not None
        d = self._line_raw[1]
        if then is not None and self._line_world is not None and \
                self.config.latency_compensation:
            dw = self._line_world[1]
            a = math.radians(then.phi_deg)
            d = np.array([math.cos(a) * dw[0] + math.sin(a) * dw[1],
                          -math.sin(a) * dw[0] + math.cos(a) * dw[1]])
        return d / max(float(np.linalg.norm(d)), 1e-12)

    def current_line(self, odom_pose: Pose) -> tuple[float, float] | None:
        """(heading_deg, offset_mm) of the tracked line in the robot frame now, or None."""
        cfg = self.config
        if cfg.latency_compensation and self._line_world is not None:
            p, d = self._line_world
            pts = world_to_pose(odom_pose, np.vstack([p, p + d]))
            return line_params(pts[0], pts[1] - pts[0])
        if self._line_raw is not None:
            return line_params(*self._line_raw)
        return None

    def frame_age(self, now: float) -> float | None:
        """Age of the newest frame (from its exposure), s."""
        if self._frame_stamp is None:
            return None
        return now - self.exposed_at(self._frame_stamp)

    def command(self, odom_pose: Pose, now: float, remaining_mm: float | None = None,
                speed_limit_mm_s: float | None = None,
                measured_mm_s: float | None = None) -> Velocity:
        """The velocity to send now: regulated speed, pure-pursuit ω, lateral vy.

        The speed is the least of cruise (reduced off the line), the landing profile for a
        stop `remaining_mm` ahead, the limit for the newest frame's age and
        `speed_limit_mm_s`.
        """
        cfg = self.config
        self.history.add(now, odom_pose)
        self._remaining = remaining_mm
        dt = 0.0 if self._last_now is None else max(0.0, now - self._last_now)
        self._last_now = now
        line_age = None if self._line_stamp is None else now - self._line_stamp
        frame_age = self.frame_age(now)
        stalled = frame_age is not None and frame_age > cfg.max_obs_age_s
        line = self.current_line(odom_pose) if not stalled else None
        if line is None:
            v_t = vy_t = w_t = 0.0
            gamma = 0.0
            heading = offset = None
        else:
            heading, offset = line
            stale = self._obs_lost or (line_age is not None and line_age > cfg.raw_hold_s)
            if stale and not cfg.latency_compensation:
                heading = offset = 0.0  # stale raw geometry would keep steering: go straight
            v_t = cfg.speed_mm_s * speed_factor(cfg, heading, offset)
            v_t = min(v_t, age_speed(cfg, frame_age))
            if speed_limit_mm_s is not None:
                v_t = min(v_t, speed_limit_mm_s)
            if remaining_mm is not None:
                # the body's own speed (it lags the set-point), for the lag still to come
                body = self._v if measured_mm_s is None else max(self._v, measured_mm_s)
                v_t = min(v_t, landing_speed(cfg, remaining_mm, body, dt))
            gamma = pure_pursuit_curvature(offset, heading, cfg.lookahead_mm)
            w_t = math.degrees(v_t * gamma)
            w_t = max(-cfg.max_omega_deg_s, min(cfg.max_omega_deg_s, w_t))
            vy_t = max(-cfg.max_vy_mm_s, min(cfg.max_vy_mm_s, cfg.lateral_gain_per_s * offset))
            if v_t == 0.0:
                vy_t = w_t = 0.0
        brake = max(cfg.decel_mm_s2, cfg.accel_mm_s2) * 1.5
        self._v = _toward(self._v, v_t, cfg.accel_mm_s2 * dt, brake * dt)
        self._vy = _toward(self._vy, vy_t, cfg.accel_mm_s2 * dt)
        if line is not None and self._v > 0 and v_t > 0:
            w_t = math.degrees(self._v * gamma)  # steer for the speed actually commanded
            w_t = max(-cfg.max_omega_deg_s, min(cfg.max_omega_deg_s, w_t))
        self._w = _toward(self._w, w_t, cfg.turn_accel_deg_s2 * dt)
        self.state = LineState(heading, offset, gamma, line_age, self._obs_lost,
                               self.in_end_zone)
        return Velocity(self._v, self._vy, self._w)

    def crawl(self, odom_pose: Pose, now: float, distance_mm: float) -> Velocity:
        """A slow move of `distance_mm` along the held line (+ forward, − back): the last
        correction of a stop that did not land within the tolerance."""
        cfg = self.config
        self.history.add(now, odom_pose)
        self._last_now = now
        line = self.current_line(odom_pose)
        heading, offset = line if line is not None else (0.0, 0.0)
        lead = max(0.0, abs(distance_mm) - abs(self._v) * cfg.body_lag_s)
        v = math.copysign(max(cfg.min_speed_mm_s,
                              min(cfg.approach_speed_mm_s / 6.0,
                                  math.sqrt(2.0 * cfg.decel_mm_s2 * lead))), distance_mm)
        vy = max(-cfg.max_vy_mm_s, min(cfg.max_vy_mm_s, cfg.lateral_gain_per_s * offset))
        w = max(-cfg.max_omega_deg_s, min(cfg.max_omega_deg_s, 2.0 * heading))
        self._v, self._vy, self._w = v, vy, w
        return Velocity(v, vy, w)

    def halt(self) -> None:
        """The set-point went to zero (a stop): the next command ramps up from rest."""
        self._v = self._vy = self._w = 0.0


def speed_factor(config: ControlConfig, heading_deg: float, offset_mm: float) -> float:
    """Cruise-speed fraction for the current heading error and offset (1 when on the line)."""
    h = max(0.0, abs(heading_deg) - config.heading_deadband_deg) / config.heading_half_deg
    e = max(0.0, abs(offset_mm) - config.offset_deadband_mm) / config.offset_half_mm
    return 1.0 / (1.0 + h + e)


# ----- progress along a run ------------------------------------------------------------------
#: After a pause, what the body coasted while it stopped counts up to these (more is taken
#: as odometry re-zeroed during the pause): along the run, beside it, and in a turn.
COAST_MAX_MM, COAST_SIDE_MM, COAST_MAX_DEG = 150.0, 50.0, 45.0


class RunProgress:
    """Distance along a straight run of one or more edges (one motion for the controller)
    from odometry, re-localised at every node of the run by its crossing tape.

    The along-run coordinate is the odometry displacement projected on the heading at the
    start. Node j (the end of edge j) lies at `nodes_mm[j]`, nominally the sum of the edge
    lengths. A crossing seen d mm ahead in a frame exposed at pose P puts a node at
    s(P) + d: accepted for the next node not yet passed when it lies within
    `relocalise_window_mm` of where that node is expected, and when seen no further than
    `relocalise_from_mm`. The node is placed by its nearest `relocalise_last` sightings
    (weighted toward the nearest: the camera's range error grows with the square of the
    distance; the odometry's only acts on the distance still to go), and the nodes after
    it move with it: the grid's distances between nodes hold, the odometry's error is what
    drifts. The crossing's
    direction is kept too (odometry frame), for a turn at the node.
    `pause()`/`resume(pose)` keep the distance done so far.
    """

    def __init__(self, lengths_mm: list[float] | tuple[float, ...],
                 config: ControlConfig | None = None,
                 history: OdometryHistory | None = None) -> None:
        if not lengths_mm or not all(v > 0 for v in lengths_mm):
            raise ValueError(f"edge lengths must be positive, got {list(lengths_mm)}")
        self.config = config or ControlConfig()
        self.history = history
        self.nominal_mm = [float(v) for v in np.cumsum(lengths_mm)]
        self.nodes_mm = list(self.nominal_mm)
        self.sightings: list[list[tuple[float, float]]] = [[] for _ in lengths_mm]
        self.crossing_headings: list[list[float]] = [[] for _ in lengths_mm]
        self._anchor: Pose | None = None
        self._last_pose: Pose | None = None
        self._done_before = 0.0
        self.travelled_mm = 0.0

    @property
    def started(self) -> bool:
        return self._anchor is not None

    def start(self, odom_pose: Pose) -> None:
        """Begin the run here: nothing travelled yet."""
        self._anchor = odom_pose
        self._done_before = 0.0
        self.travelled_mm = 0.0
        self.nodes_mm = list(self.nominal_mm)
        self.sightings = [[] for _ in self.nominal_mm]
        self.crossing_headings = [[] for _ in self.nominal_mm]
        self._last_pose = odom_pose

    def resume(self, odom_pose: Pose) -> None:
        """Continue after a pause from `odom_pose`, keeping the distance already done. What
        the body coasted while it stopped (no update saw it) counts when it is a coast:
        forward along the edge, at most COAST_MAX_MM, nearly straight; a bigger jump is
        odometry re-zeroed during the pause, not distance driven."""
        if self._anchor is None:
            self.start(odom_pose)
            return
        last = self._last_pose
        if last is not None:
            h = math.radians(self._anchor.phi_deg)
            dx, dy = odom_pose.x - last.x, odom_pose.y - last.y
            along = dx * math.cos(h) + dy * math.sin(h)
            side = -dx * math.sin(h) + dy * math.cos(h)
            if 0.0 <= along <= COAST_MAX_MM and abs(side) <= COAST_SIDE_MM:
                self.travelled_mm += along
        self._done_before = self.travelled_mm
        self._anchor = Pose(odom_pose.x, odom_pose.y, self._anchor.phi_deg)
        self._last_pose = odom_pose

    def along(self, pose: Pose) -> float:
        """The along-run coordinate of a pose, mm."""
        a = self._anchor
        assert a is not None
        h = math.radians(a.phi_deg)
        return self._done_before + (pose.x - a.x) * math.cos(h) + (pose.y - a.y) * math.sin(h)

    def remaining_mm(self, j: int = -1) -> float:
        """Distance left to node j (default: the run's end), mm."""
        return self.nodes_mm[j] - self.travelled_mm

    def start_of(self, j: int) -> float:
        """Where edge j begins along the run (its start node's estimate), mm."""
        return 0.0 if j == 0 else self.nodes_mm[j - 1]

    def confirmed(self, j: int) -> bool:
        """Was node j seen (its crossing), or only reckoned on odometry?"""
        return bool(self.sightings[j])

    def crossing_heading_deg(self, j: int) -> float | None:
        """Direction of node j's crossing tape in the odometry frame (circular mean of the
        sightings, 0-180°), or None when it was not seen."""
        hs = self.crossing_headings[j]
        if not hs:
            return None
        a = np.radians(np.asarray(hs) * 2.0)               # axial data: double the angles
        return float(math.degrees(math.atan2(np.sin(a).mean(), np.cos(a).mean())) / 2.0)

    def update(self, odom_pose: Pose, obs: LineObservation | None = None,
               stamp: float | None = None, exposed: float | None = None) -> None:
        """Advance to this pose; `obs` may carry a crossing seen in a frame exposed at
        `exposed` (default: its stamp) on the clock."""
        if self._anchor is None:
            self.start(odom_pose)
        cfg = self.config
        self.travelled_mm = self.along(odom_pose)
        self._last_pose = odom_pose
        crossing = observation_crossing_mm(obs)
        if crossing is None:
            return
        then = odom_pose
        t = exposed if exposed is not None else stamp
        if cfg.latency_compensation and t is not None and self.history is not None:
            then = self.history.at(t) or odom_pose
        s_then = self.along(then)
        node_s = s_then + crossing
        # the nodes ahead that the camera can see (not passed, not under it, not too far);
        # the crossing is the one nearest to where it was seen
        if crossing > cfg.relocalise_from_mm:
            return                          # too far: the calibration's range error is large
        ahead = [j for j, n in enumerate(self.nodes_mm)
                 if 150.0 <= n - s_then <= cfg.relocalise_from_mm + cfg.relocalise_window_mm]
        if not ahead:
            return
        j = min(ahead, key=lambda i: abs(node_s - self.nodes_mm[i]))
        if abs(node_s - self.nodes_mm[j]) <= cfg.relocalise_window_mm:
            self.sightings[j].append((node_s, crossing))
            self._place()
            heading = getattr(obs, "crossing_heading_deg", None)
            if heading is not None:
                self.crossing_headings[j].append(then.phi_deg + heading)

    def _place(self) -> None:
        """Every sighted node from its nearest sightings, weighted by 1/distance⁴ (a
        calibration's range error grows with the square of the distance: the crossing seen
        at the bottom of the view, ~200 mm ahead, is off by a few mm where one 500 mm ahead
        is off by 20-60), and each node not seen from the last one before it."""
        cfg = self.config
        for j, seen in enumerate(self.sightings):
            if not seen:
                continue
            nearest = sorted(seen, key=lambda sd: sd[1])[:cfg.relocalise_last]
            node = np.array([n for n, _ in nearest])
            w = (cfg.look_ahead_mm / np.maximum([d for _, d in nearest], 100.0)) ** 4
            self.nodes_mm[j] = float(np.sum(w * node) / np.sum(w))
        shift = 0.0
        for j in range(len(self.nodes_mm)):
            if self.sightings[j]:
                shift = self.nodes_mm[j] - self.nominal_mm[j]
            else:
                self.nodes_mm[j] = self.nominal_mm[j] + shift


class EdgeProgress(RunProgress):
    """Progress along a single edge: a run of one (kept for the single-edge callers)."""

    def __init__(self, length_mm: float, config: ControlConfig | None = None,
                 history: OdometryHistory | None = None) -> None:
        if not length_mm > 0:
            raise ValueError(f"edge length must be positive, got {length_mm}")
        super().__init__([length_mm], config, history)
        self.length_mm = float(length_mm)

    @property
    def end_mm(self) -> float:
        return self.nodes_mm[0]

    @property
    def crossings(self) -> list[float]:
        return [s for s, _ in self.sightings[0]]

    def update(self, odom_pose: Pose, obs: LineObservation | None = None,  # type: ignore[override]
               stamp: float | None = None, exposed: float | None = None
               ) -> tuple[float, bool]:
        """(remaining_mm, done) after this tick."""
        super().update(odom_pose, obs, stamp, exposed)
        remaining = self.remaining_mm()
        return remaining, remaining <= self.config.stop_margin_mm


# ----- turns ---------------------------------------------------------------------------------
class TurnController:
    """Rotate in place by `angle_deg` (trapezoidal rate), check on odometry, align to the tape.

    The rotation is an open-loop trapezoid on the commanded angle (the integral of the
    rates sent), sent `body_lag_s` ahead (rate + lag × its change) so that the lagging
    body follows the trapezoid itself and is at rest when it ends. Once it is at rest,
    odometry measures what was really turned and small corrections follow.

    Alignment: when the crossing tape at the node was seen on the way there (`start(...,
    target_deg)`: its direction in the odometry frame), the turn aims at it and is done
    when it is there, with no stop to look. Otherwise (align phase) a frame captured at
    rest gives the tape's heading error and the robot rotates onto it, until within
    `align_tolerance_deg`. Phases: rotate → settle → (rotate …) → [align → correct → settle
    → align …] → done. `resume(pose, now)` after a pause continues with what is left.
    """

    def __init__(self, angle_deg: float, config: ControlConfig | None = None,
                 history: OdometryHistory | None = None) -> None:
        self.config = config or ControlConfig()
        self.nominal_deg = float(angle_deg)
        self.angle_deg = float(angle_deg)
        self.target_source = "odometry"   # or "crossing": aimed at the tape seen on the way
        self._lead = 0.0
        self.history = history if history is not None else OdometryHistory(self.config.history_s)
        self.phase = "idle"
        self.aligned: bool | None = None
        self.align_error_deg: float | None = None
        self.corrections: list[float] = []
        self._turned = 0.0            # odometry angle turned since start
        self._last_phi: float | None = None
        self._last_now: float | None = None
        self._last_dt = 0.05
        self._rate = 0.0
        self._w = 0.0
        self._seg_target = 0.0        # the current rotation segment, deg
        self._seg_cmd = 0.0           # the modelled body's angle so far in it
        self._seg_from = 0.0          # odometry angle turned when it began
        self._body_rate = 0.0         # the modelled body's rate
        self._seg_kind = "rotate"
        self._odo_fixes = 0
        self._settle_from = 0.0
        self._rest_since = 0.0
        self._align_started: float | None = None
        self._pending: tuple[LineObservation, float] | None = None

    # ----- life cycle -----------------------------------------------------------------
    def start(self, odom_pose: Pose, now: float, target_deg: float | None = None) -> None:
        """Begin the turn from rest at this pose; `target_deg`: the direction (odometry
        frame, either way along the tape) to end on, trusted within
        `turn_crossing_max_deg` of the nominal turn."""
        cfg = self.config
        self.angle_deg = self.nominal_deg
        self.target_source = "odometry"
        if target_deg is not None and cfg.turn_to_crossing:
            want = odom_pose.phi_deg + self.nominal_deg
            diffs = [wrap_deg(target_deg + flip - want) for flip in (0.0, 180.0)]
            diff = min(diffs, key=abs)
            if abs(diff) <= cfg.turn_crossing_max_deg:
                self.angle_deg = self.nominal_deg + diff
                self.target_source = "crossing"
        self._turned = 0.0
        self._last_phi = odom_pose.phi_deg
        self._last_now = now
        self._w = 0.0
        self._rate = 0.0
        self.aligned = None
        self.align_error_deg = None
        self.corrections = []
        self._odo_fixes = 0
        self._align_started = None
        self._pending = None
        self._segment(self.angle_deg, "rotate")
        self.history.add(now, odom_pose)

    def resume(self, odom_pose: Pose, now: float) -> None:
        """Continue after a pause (the base was stopped): the angle already turned counts."""
        if self.phase == "idle":
            self.start(odom_pose, now)
            return
        if self._last_phi is not None:  # what the body turned while it stopped counts too
            coast = wrap_deg(odom_pose.phi_deg - self._last_phi)
            if abs(coast) <= COAST_MAX_DEG:  # more is odometry re-zeroed, not a coast
                self._turned += coast
        self._last_phi = odom_pose.phi_deg
        self._last_now = now
        self._w = 0.0
        self._pending = None
        if self.phase == "done":
            return
        if self._align_started is None:
            self._segment(self.remaining_deg, "rotate")
        else:
            self.phase = "align"
            self._rest_since = now
            self._align_started = now
        self.history.add(now, odom_pose)

    def _segment(self, angle: float, kind: str) -> None:
        self._seg_target = angle
        self._seg_cmd = 0.0
        self._body_rate = 0.0
        self._seg_from = self._turned
        self._seg_kind = kind
        self.phase = kind

    @property
    def remaining_deg(self) -> float:
        """Angle left to the turn's target, by odometry."""
        return self.angle_deg - self._turned

    def observe(self, obs: LineObservation, stamp: float) -> None:
        """Offer a new line observation (used in the align phase only)."""
        self._pending = (obs, stamp)

    # ----- ticks ----------------------------------------------------------------------
    def _track(self, odom_pose: Pose, now: float) -> float:
        self.history.add(now, odom_pose)
        dt = 0.0 if self._last_now is None else max(0.0, now - self._last_now)
        if self._last_phi is not None:
            d = wrap_deg(odom_pose.phi_deg - self._last_phi)
            self._turned += d
            if dt > 0:
                self._rate = d / dt
        self._last_phi = odom_pose.phi_deg
        self._last_now = now
        if dt > 0:
            self._last_dt = dt
        return dt

    def _rotate(self, dt: float) -> bool:
        """One tick of the segment: True when the body (as modelled) is on its target.

        The trapezoid (`turn_accel_deg_s2`, `turn_speed_deg_s`) is planned for the *body*,
        which follows the rate sent with a first-order lag of `body_lag_s`: the rate sent
        each tick is the one that brings the modelled body to the planned rate at the next
        tick (the lag's exact inverse for a rate held for a tick), braking for what odometry
        says is left. The lagging body thus comes to rest on the target when the plan ends.
        """
        cfg = self.config
        a, h = cfg.turn_accel_deg_s2, self._last_dt
        tau = cfg.body_lag_s
        b0 = self._body_rate
        if dt > 0:                              # the body under last tick's rate
            if tau > 0:
                b1 = self._w + (b0 - self._w) * math.exp(-dt / tau)
                self._seg_cmd += self._w * dt - tau * (b1 - b0)
            else:
                b1 = self._w
                self._seg_cmd += self._w * dt
            self._body_rate = b0 = b1
        # what is left by odometry (the wheels' own count: a plant that differs from the model
        # a little is followed all the same); the body's rate from the model
        rem = self._seg_target - (self._turned - self._seg_from)
        if abs(rem) < 0.25 or (rem * self._seg_target < 0 and abs(b0) < cfg.min_turn_rate_deg_s):
            self._w = 0.0
            self._body_rate = 0.0
            return True
        # the body rate that still stops within what is left after the coming tick
        ahead = max(0.0, abs(rem) - abs(b0) * h)
        peak = math.sqrt(2.0 * a * ahead)
        top = 0.95 * cfg.turn_speed_deg_s       # headroom for the lead above the body's rate
        want = math.copysign(max(cfg.min_turn_rate_deg_s, min(top, peak)), rem)
        want = _toward(b0, want, a * h)
        if abs(want) * h > abs(rem) and abs(b0) * h <= abs(rem):
            want = rem / h                      # the last partial step ends on the target
        w = want
        if tau > 0:
            e = math.exp(-h / tau)
            w = (want - e * b0) / (1.0 - e)
        # never above the turn rate (the motors' own limit); the model integrates what is sent
        self._w = max(-cfg.turn_speed_deg_s, min(cfg.turn_speed_deg_s, w))
        return False

    def command(self, odom_pose: Pose, now: float) -> tuple[Velocity, bool]:
        """The velocity for this tick and whether the turn (with alignment) is finished."""
        cfg = self.config
        if self.phase == "idle":
            self.start(odom_pose, now)
        dt = self._track(odom_pose, now)
        if self.phase == "done":
            return Velocity(), True
        if self.phase in ("rotate", "correct"):
            if not self._rotate(dt):
                return Velocity(0.0, 0.0, self._w), False
            self.phase = "settle"
            self._settle_from = now
        if self.phase == "settle":
            waited = now - self._settle_from
            at_rest = abs(self._rate) <= cfg.rest_rate_deg_s and waited >= cfg.settle_s
            if not at_rest and waited < cfg.settle_s + cfg.settle_timeout_s:
                return Velocity(), False
            return self._after_settle(now)
        return self._align(odom_pose, now)

    def _after_settle(self, now: float) -> tuple[Velocity, bool]:
        cfg = self.config
        if self._seg_kind == "rotate":
            err = self.remaining_deg
            if abs(err) > cfg.turn_tolerance_deg and self._odo_fixes < cfg.odometry_fixes:
                self._odo_fixes += 1
                self._segment(err, "rotate")
                return Velocity(0.0, 0.0, 0.0), False
            if self.target_source == "crossing":
                self.phase = "done"            # aimed at the crossing seen on the way
                self.aligned = True
                return Velocity(), True
            if not cfg.align_after_turn:
                self.phase = "done"
                return Velocity(), True
            if self._align_started is None:
                self._align_started = now
        self.phase = "align"
        self._rest_since = self._settle_from if cfg.latency_compensation else now
        return Velocity(), False

    def _align(self, odom_pose: Pose, now: float) -> tuple[Velocity, bool]:
        """Wait for a frame captured at rest; rotate by the tape's heading error."""
        cfg = self.config
        assert self._align_started is not None
        if now - self._align_started > cfg.align_timeout_s:
            self.phase = "done"
            if self.aligned is None:
                self.aligned = False
            return Velocity(), True
        if self._pending is None:
            return Velocity(), False
        obs, stamp = self._pending
        self._pending = None
        pts = observation_points(obs)
        if stamp < self._rest_since or pts is None:
            return Velocity(), False
        c, d = fit_line(pts)
        heading, _ = line_params(c, d)
        if cfg.latency_compensation:
            then = self.history.at(stamp) or odom_pose
            heading -= wrap_deg(odom_pose.phi_deg - then.phi_deg)
        # after a turn measured on odometry the tape cannot be far off: a frame that says
        # so shows something else (a red tile, a cable), not the tape to align to
        if abs(wrap_deg(self._turned + heading - self.angle_deg)) > 2.0 * cfg.turn_crossing_max_deg:
            return Velocity(), False
        self.align_error_deg = heading
        self.corrections.append(heading)
        if abs(heading) <= cfg.align_tolerance_deg or len(self.corrections) > cfg.align_max_tries:
            self.aligned = abs(heading) <= cfg.align_tolerance_deg
            self.phase = "done"
            return Velocity(), True
        self._segment(heading, "correct")
        return Velocity(), False
