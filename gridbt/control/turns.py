"""Turns in place: a trapezoid on the commanded angle led for the body's lag, checked
on odometry, aimed at the crossing tape seen on the way or aligned to the tape at rest."""

from __future__ import annotations

import math

from gridbt.control.config import ControlConfig
from gridbt.control.geometry import (
    OdometryHistory,
    fit_line,
    line_params,
    observation_points,
    wrap_deg,
)
from gridbt.control.progress import COAST_MAX_DEG
from gridbt.control.regulation import toward
from gridbt.hw.interfaces import Pose, Velocity
from gridbt.perception.observation import LineObservation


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
        want = toward(b0, want, a * h)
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
