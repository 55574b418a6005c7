"""The camera's delay, measured on the move: when was a frame exposed, against its stamp?

A frame's stamp is whatever its driver knows: the time a snapshot was asked for (the
exposure follows a sensor frame later, ~40 ms), or the time a stream's frame came in (the
exposure was the whole latency earlier, ~190 ms on the lab's camera). Placing a frame at
the wrong odometry pose puts every crossing it shows off by speed × the error along the
tape (69 mm at 300 mm/s for 230 ms), which nothing else in the run can tell from a
calibration error: the delay has to be measured.

The measure: the tape is a straight line on the floor that does not move. Each frame's
line direction, placed at the odometry heading of a candidate exposure time, is one
estimate of the tape's direction in the odometry frame. At the right delay it stands still
up to the detector's noise and a slow wander (the body slips and turns a little more or
less than its wheels say, ~3°/m: so what counts is the scatter about a straight trend over
`WINDOW` frames); at a wrong one every change of the body's turning rate shows, by the
rate × the error. The sharpest measure is the end of a turn (180°/s: 230 ms wrong is 40°);
a gently steered straight run hardly tells (and in a closed loop the steering answers the
slip the camera saw, which biases it). So the delay is the least robust scatter over a
grid of candidates, summed over the stretches of tape so far, with a weak pull toward the
snapshot camera's 40 ms, and it is taken only once sharp (`SHARP_S`), once the body
turned in the frames it rests on (`EXCITE_MIN`) and once it rejects the 40 ms (`REJECT_S`):
until then the 40 ms stand (a delay within ~50 ms of them is not told from the measure's
own error, 12 mm at the approach's 300 mm/s). A frame cannot
have been exposed after it came in: delays beyond that are not candidates. Along the tape
a wrong delay shows nothing at a steady speed, which is why the direction, not the
crossings, measures it; when the delay moves, the run's crossings are placed again
(`RunProgress.redelay`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from gridbt.hw.interfaces import Pose

#: the candidate delays, s: from a stream stamped on arrival at 0.6 s latency (beyond it the
#: frames are too few and too late to tell the delay from the slip) to a snapshot's 0.5 s
GRID_S = np.arange(-0.6, 0.5001, 0.005)
#: the snapshot camera's delay: the estimate where nothing moved enough to tell (s), and
#: how firmly the estimate is pulled toward it (as this many frames off by `PRIOR_SPAN_S`)
PRIOR_S, PRIOR_SPAN_S, PRIOR_WEIGHT = 0.040, 0.3, 1.0
#: the measured delay is taken once the scatter's curvature puts it within this, s (the
#: straight runs alone: ±40-160 ms after a few metres; the end of a turn: ±5-15 ms)
SHARP_S = 0.025
#: …and once it is this many spans and at least REJECT_S off the snapshot's delay
REJECT_SPANS, REJECT_S = 4.0, 0.05
#: …and once the body turned enough in the frames it rests on: the squared wander of its
#: odometry heading about the windows' trends, in SIGMA_DEG (the end of a 90° turn: 200-300;
#: a straight run steered gently: ~10; a delay that puts the frames where the body stood: ~70)
EXCITE_MIN = 120.0
#: the detector's noise on one frame's line direction, deg: the scale of the wander
SIGMA_DEG = 0.5
#: frames taken together: the line's direction in the odometry frame is not constant (the
#: body slips sideways and turns a little more or less than its wheels say: ~3°/m), so
#: what counts is its wander about a straight trend over this many frames (~1 s)
WINDOW = 5
#: a stretch of tape is at most this long (s) and this many frames (odometry's heading
#: drift and nodes laid off the grid bend a long one)
SEGMENT_S, SEGMENT_FRAMES = 4.0, 16


def _huber(r: np.ndarray, k: float = 2.0) -> np.ndarray:
    """Huber's loss of normalised residuals: a false line in one frame is not a trend."""
    a = np.abs(r)
    out: np.ndarray = np.where(a <= k, 0.5 * r * r, k * (a - 0.5 * k))
    return out


@dataclass(frozen=True)
class DelayEstimate:
    """The measured delay (ms, exposure after stamp) and what it rests on."""

    delay_ms: float
    frames: int                 # frames of tape used
    segments: int               # stretches of straight tape they came from
    measured: bool              # from the image (False: fixed by config, or nothing yet)
    span_ms: float | None = None  # the curvature's ± (one standard error), ms
    best_ms: float | None = None  # the least scatter's delay (taken once span ≤ SHARP_S)
    turning: float | None = None  # the body's turning in the frames at best_ms (EXCITE_MIN)

    def to_json(self) -> dict[str, Any]:
        def r(v: float | None) -> float | None:
            return None if v is None else round(float(v), 1)
        return {"delay_ms": r(self.delay_ms), "frames": self.frames,
                "segments": self.segments, "measured": self.measured,
                "span_ms": r(self.span_ms), "best_ms": r(self.best_ms),
                "turning": r(self.turning)}


class FrameDelay:
    """The delay between a frame's stamp and its exposure: fixed (`control.frame_delay_ms`
    a number) or measured (`auto`), one per mission run (the line runs share it).

    Feed it every tick's odometry (`note_odometry`) and every frame's tape line in the
    robot frame (`note_line`, with the time it came in); `new_segment()` where the tape
    being followed changes (a run begins). `delay_s` is the current value.
    """

    def __init__(self, frame_delay_ms: float | str = "auto") -> None:
        self.auto = frame_delay_ms == "auto"
        self._fixed_s = PRIOR_S if self.auto else float(frame_delay_ms) / 1000.0
        self._delay_s = self._fixed_s
        self._odo_t: deque[float] = deque()
        self._odo: deque[tuple[float, float, float]] = deque()
        self._frames: list[tuple[float, float, np.ndarray, np.ndarray]] = []
        self._closed = np.zeros((2, len(GRID_S)))    # scatter, and the body's own turning
        self._closed_frames = 0
        self._segments = 0
        self._bound_s = math.inf          # no frame is exposed after it came in
        self._span_s: float | None = None
        self._best_s: float | None = None    # the least scatter's delay, sharp or not
        self._measured = False
        self._excite = 0.0
        self._last_stamp: float | None = None
        #: the camera's frame interval, s (None: fewer than two frames yet)
        self.frame_interval_s: float | None = None

    @property
    def delay_s(self) -> float:
        return self._delay_s

    def exposed_at(self, stamp: float) -> float:
        """The time a frame with this stamp was exposed."""
        return stamp + self._delay_s

    def estimate(self) -> DelayEstimate:
        frames = self._closed_frames + len(self._frames)
        return DelayEstimate(self._delay_s * 1000.0, frames,
                             self._segments + (1 if self._frames else 0),
                             self._measured,
                             None if self._span_s is None else self._span_s * 1000.0,
                             None if self._best_s is None else self._best_s * 1000.0,
                             self._excite)

    def note_frame(self, stamp: float) -> None:
        """A new frame with this stamp: the camera's frame interval follows (a running mean
        of the stamps' steps; the approach before a stop is sized from it)."""
        last = self._last_stamp
        self._last_stamp = stamp
        if last is None or stamp <= last:
            return
        dt = stamp - last
        self.frame_interval_s = dt if self.frame_interval_s is None \
            else 0.8 * self.frame_interval_s + 0.2 * dt

    def note_odometry(self, t: float, pose: Pose) -> None:
        """The odometry pose at time t (kept ~4 s beyond the longest candidate delay)."""
        if not self.auto:
            return
        if self._odo_t and t <= self._odo_t[-1]:
            if t == self._odo_t[-1]:
                self._odo[-1] = (pose.x, pose.y, self._unwrap(pose.phi_deg, -2))
            return
        self._odo_t.append(t)
        self._odo.append((pose.x, pose.y, self._unwrap(pose.phi_deg, -1)))
        horizon = SEGMENT_S + abs(GRID_S[0]) + 2.0
        while len(self._odo_t) > 2 and self._odo_t[1] < t - horizon:
            self._odo_t.popleft()
            self._odo.popleft()

    def _unwrap(self, phi: float, ref: int) -> float:
        """The heading continued from the last sample's (no jump at ±180°)."""
        if not self._odo or len(self._odo) < -ref:
            return phi
        last = self._odo[ref][2]
        return last + ((phi - last + 180.0) % 360.0 - 180.0)

    def new_segment(self, keep_s: float = 0.0) -> None:
        """The tape followed from here on is another line (a turn or a run begins); the
        frames stamped within `keep_s` of the newest stay with the new one (a run that
        begins after a turn: the turn's last frames show its tape)."""
        keep: list[tuple[float, float, np.ndarray, np.ndarray]] = []
        if keep_s > 0 and self._frames:
            newest = self._frames[-1][0]
            keep = [f for f in self._frames if f[0] >= newest - keep_s]
            if len(keep) == len(self._frames):
                return
            self._frames = self._frames[:len(self._frames) - len(keep)]
        if not self.auto or not self._frames:
            self._frames = keep
            return
        if len(self._frames) >= 3:
            self._closed += self._cost(self._frames)
            self._closed_frames += len(self._frames)
            self._segments += 1
        self._frames = keep

    def note_line(self, stamp: float, arrived: float, point: np.ndarray,
                  direction: np.ndarray) -> None:
        """A frame stamped `stamp` that came in at `arrived` showed the tape as the line
        through `point` along `direction` (robot frame, mm); the estimate follows."""
        if not self.auto:
            return
        self._bound_s = min(self._bound_s, arrived - stamp)
        if not self._odo_t or stamp + GRID_S[0] < self._odo_t[0]:
            return         # odometry does not reach back to every candidate exposure
        if self._frames and (stamp - self._frames[0][0] > SEGMENT_S
                             or len(self._frames) >= SEGMENT_FRAMES):
            self.new_segment()
        d = np.asarray(direction, dtype=float)
        d = d / max(float(np.linalg.norm(d)), 1e-12)
        if d[0] < 0:
            d = -d
        p = np.asarray(point, dtype=float)
        self._frames.append((stamp, arrived, p, d))
        self._update()

    def _cost(self, frames: list[tuple[float, float, np.ndarray, np.ndarray]]
              ) -> np.ndarray:
        """The line's robust wander over one stretch at every candidate delay: in every
        `WINDOW` consecutive frames, the line's direction (odometry frame) less its
        straight-line trend in time."""
        t_odo = np.fromiter(self._odo_t, float, len(self._odo_t))
        if len(t_odo) < 2 or len(frames) < WINDOW:
            return np.zeros((2, len(GRID_S)))
        odo = np.asarray(self._odo, dtype=float)
        stamps = np.array([f[0] for f in frames])
        dirs = np.array([f[3] for f in frames])
        t = stamps[None, :] + GRID_S[:, None]                         # (G, K)
        phi = np.interp(t, t_odo, odo[:, 2])
        theta = phi + np.degrees(np.arctan2(dirs[:, 1], dirs[:, 0]))[None, :]  # the line
        out = np.zeros((2, len(GRID_S)))
        for i in range(len(frames) - WINDOW + 1):
            ts = stamps[i:i + WINDOW]
            a = np.column_stack([np.ones(WINDOW), ts - ts.mean()])
            resid = np.eye(WINDOW) - a @ np.linalg.pinv(a)            # less the trend
            win = theta[:, i:i + WINDOW]
            win = (win - win[:, :1] + 90.0) % 180.0 - 90.0      # a line's direction is axial
            out[0] += np.sum(_huber((win @ resid.T) / SIGMA_DEG), axis=1)
            out[1] += np.sum(((phi[:, i:i + WINDOW] @ resid.T) / SIGMA_DEG) ** 2, axis=1)
        return out

    def _update(self) -> None:
        both = self._closed + (self._cost(self._frames) if len(self._frames) >= 3 else 0.0)
        frames = self._closed_frames + len(self._frames)
        if frames < 6:
            return
        cost, excite = both[0], both[1]
        cost = cost + PRIOR_WEIGHT * ((GRID_S - PRIOR_S) / PRIOR_SPAN_S) ** 2
        cost = np.where(GRID_S <= self._bound_s + 0.02, cost, np.inf)
        i = int(np.argmin(cost))
        best = float(GRID_S[i])
        span = math.inf
        if 0 < i < len(GRID_S) - 1 and np.isfinite(cost[i - 1]) and np.isfinite(cost[i + 1]):
            a, b, c = cost[i - 1], cost[i], cost[i + 1]
            curv = a - 2.0 * b + c
            if curv > 0:
                step = float(GRID_S[1] - GRID_S[0])
                best += 0.5 * step * (a - c) / curv
                span = step / math.sqrt(curv)   # Δcost = ½ at ±span
        self._span_s = span if math.isfinite(span) else None
        self._best_s = best
        self._excite = float(excite[i])
        # sharp, and the body turned in those frames by odometry (a delay that puts every
        # frame where the body stood still explains a gently steered run as well)
        # (else the image has not told yet: keep the prior), and once it rejects the
        # snapshot's 40 ms (a few ms off them are the measure's own error, ±10-25 ms)
        if span <= SHARP_S and self._excite >= EXCITE_MIN \
                and abs(best - PRIOR_S) >= max(REJECT_SPANS * span, REJECT_S):
            self._delay_s = best
            self._measured = True
