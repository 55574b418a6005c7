"""The line follower: pure pursuit on the latest tape observation, and the lookahead's
stability limit.

The follower is driven tick by tick by the behaviour-tree skills; it never talks to
hardware. Latency compensation: a camera observation carries its capture stamp; its floor
points are moved into the current pose with the odometry poses recorded since then (an
`OdometryHistory`, shared between the controllers of one run). Conventions and the pure
pursuit formula: `gridbt.control.geometry`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from gridbt.control.config import ControlConfig
from gridbt.control.frame_delay import PRIOR_S, FrameDelay
from gridbt.control.geometry import (
    OdometryHistory,
    fit_line,
    line_params,
    observation_points,
    pose_to_world,
    pure_pursuit_curvature,
    world_to_pose,
    wrap_deg,
)
from gridbt.control.regulation import target_speed, toward
from gridbt.hw.interfaces import Pose, Velocity
from gridbt.perception.observation import LineObservation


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
    result: bool = abs((arg[-1] - arg[0]) - n * math.pi / 2.0) < math.pi / 4.0
    return result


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
    exposure is taken `frame_delay_ms` after a frame's stamp, or where the mission's
    `FrameDelay` (`timing`, set by the skills) puts it when measured.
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
        #: the mission's measured frame delay (None: control.frame_delay_ms, 40 ms if auto)
        self.timing: FrameDelay | None = None
        #: the line fitted to the last frame's tape points (robot frame: point, direction),
        #: None when the last frame gave no fit of its own (held direction, no tape)
        self.last_fit: tuple[np.ndarray, np.ndarray] | None = None
        self._interval_s: float | None = None   # without `timing`: the frame interval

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
        if self.timing is not None:
            return self.timing.exposed_at(stamp)
        delay = self.config.frame_delay_ms
        return stamp + (PRIOR_S if delay == "auto" else float(delay) / 1000.0)

    @property
    def last_exposed(self) -> float | None:
        """When the newest frame was exposed (None: no frame yet)."""
        return None if self._frame_stamp is None else self.exposed_at(self._frame_stamp)

    def note_frame(self, stamp: float) -> None:
        """A new frame arrived (with or without tape): its age sets the speed limit, and the
        time since the last one the camera's frame interval (a running mean)."""
        if self.timing is not None:
            self.timing.note_frame(stamp)
        elif self._frame_stamp is not None and stamp > self._frame_stamp:
            dt = stamp - self._frame_stamp
            self._interval_s = dt if self._interval_s is None \
                else 0.8 * self._interval_s + 0.2 * dt
        self._frame_stamp = stamp

    @property
    def frame_interval_s(self) -> float | None:
        """The camera's frame interval (the mission's, once measured), s."""
        return self.timing.frame_interval_s if self.timing is not None else self._interval_s

    def observe(self, obs: LineObservation, stamp: float) -> bool:
        """Take a new line observation with this stamp; False when it has no line.

        Near the end of the run, points at or beyond the stop belong to the next edge's
        tape (which may run at another angle) and are not used as the line: with one
        point left only the offset is updated; with none, a straight continuation seen past
        the node (it starts at the node) gives the node's lateral position; else the line
        is held (on odometry).
        """
        self.note_frame(stamp)
        self.last_fit = None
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
            fitted = True
        elif self._line_raw is not None:
            c, d = pts[0], self._held_direction(then)
            fitted = False
        else:
            return True
        if not self._plausible(c, d, then):
            self._obs_lost = True
            return False
        self._line_raw = (c, d)
        if fitted:
            self.last_fit = (c, d)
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
        result: np.ndarray = d / max(float(np.linalg.norm(d)), 1e-12)
        return result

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
            # the body's own speed (it lags the set-point), for the lag still to come
            body = self._v if measured_mm_s is None else max(self._v, measured_mm_s)
            v_t = target_speed(cfg, heading_deg=heading, offset_mm=offset,
                               frame_age_s=frame_age, limit_mm_s=speed_limit_mm_s,
                               remaining_mm=remaining_mm, body_mm_s=body, tick_s=dt,
                               frame_interval_s=self.frame_interval_s)
            gamma = pure_pursuit_curvature(offset, heading, cfg.lookahead_mm)
            w_t = math.degrees(v_t * gamma)
            w_t = max(-cfg.max_omega_deg_s, min(cfg.max_omega_deg_s, w_t))
            vy_t = max(-cfg.max_vy_mm_s, min(cfg.max_vy_mm_s, cfg.lateral_gain_per_s * offset))
            if v_t == 0.0:
                vy_t = w_t = 0.0
        brake = max(cfg.decel_mm_s2, cfg.accel_mm_s2) * 1.5
        self._v = toward(self._v, v_t, cfg.accel_mm_s2 * dt, brake * dt)
        self._vy = toward(self._vy, vy_t, cfg.accel_mm_s2 * dt)
        if line is not None and self._v > 0 and v_t > 0:
            w_t = math.degrees(self._v * gamma)  # steer for the speed actually commanded
            w_t = max(-cfg.max_omega_deg_s, min(cfg.max_omega_deg_s, w_t))
        self._w = toward(self._w, w_t, cfg.turn_accel_deg_s2 * dt)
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
