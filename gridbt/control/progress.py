"""Progress along a straight run of edges: odometry re-localised by the crossings."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from gridbt.control.config import ControlConfig
from gridbt.control.geometry import OdometryHistory, observation_crossing_mm, wrap_deg
from gridbt.hw.interfaces import Pose
from gridbt.perception.observation import LineObservation

#: After a pause, what the body coasted while it stopped counts up to these (more is taken
#: as odometry re-zeroed during the pause): along the run, beside it, and in a turn.
COAST_MAX_MM, COAST_SIDE_MM, COAST_MAX_DEG = 150.0, 50.0, 45.0


class RunProgress:
    """Distance along a straight run of one or more edges (one motion for the controller)
    from odometry, re-localised at every node of the run by its crossing tape.

    The along-run coordinate is the sum of odometry's steps along the body's heading (the
    follower holds the body on the tape, so this is the distance along the tape; a
    projection on the heading at the start would lose count as odometry's heading drifts,
    0.3°/m: 1.7 m short after a 49 m run). Node j (the end of edge j) lies at
    `nodes_mm[j]`, nominally the sum of the edge lengths. A crossing seen d mm ahead in a
    frame exposed at pose P puts a node at s(P) + d: accepted for the next node not yet
    passed when it lies within `relocalise_window_mm` of where that node is expected, and
    when seen no further than `relocalise_from_mm`. The node is placed by its nearest
    `relocalise_last` sightings (weighted toward the nearest: the camera's range error
    grows with the square of the distance; the odometry's only acts on the distance still
    to go), and the nodes after it move with it: the grid's distances between nodes hold,
    the odometry's error is what drifts. The crossing's direction is kept too (odometry
    frame), for a turn at the node.
    `pause()`/`resume(pose)` keep the distance done so far; `relocalise(j, along_mm)` puts
    node j where another sensor (a floor marker) says it is.
    """

    def __init__(self, lengths_mm: list[float] | tuple[float, ...],
                 config: ControlConfig | None = None,
                 history: OdometryHistory | None = None) -> None:
        if not lengths_mm or not all(v > 0 for v in lengths_mm):
            raise ValueError(f"edge lengths must be positive, got {list(lengths_mm)}")
        self.config = config or ControlConfig()
        self.history = history
        #: the grid's edge lengths (edge j ends at node j), mm
        self.lengths_mm = [float(v) for v in lengths_mm]
        self.nominal_mm = [float(v) for v in np.cumsum(lengths_mm)]
        self.nodes_mm = list(self.nominal_mm)
        self.sightings: list[list[tuple[float, float]]] = [[] for _ in lengths_mm]
        self.crossing_headings: list[list[float]] = [[] for _ in lengths_mm]
        #: per node, the exposure time of each sighting (None: not known), for `redelay`
        self.sighting_t: list[list[float | None]] = [[] for _ in lengths_mm]
        #: per node, where the run stood (along it) at each sighting's exposure, mm
        self.sighting_s: list[list[float]] = [[] for _ in lengths_mm]
        #: the distances seen corrected by the calibration's self-check (None: as seen)
        self.correct: Callable[[float], float] | None = None
        self.fixes: dict[int, float] = {}          # nodes placed by relocalise()
        #: odometry mm per true mm along the run, once measured (a floor marker:
        #: gridbt.control.relocalise.rescale); a crossing d mm ahead is d × this on odometry
        self.odometry_scale = 1.0
        self._anchor: Pose | None = None
        self._last_pose: Pose | None = None
        self.travelled_mm = 0.0
        self._body_mm = [0.0, 0.0]   # odometry's steps in the body frame: forward, left

    @property
    def started(self) -> bool:
        return self._anchor is not None

    def start(self, odom_pose: Pose) -> None:
        """Begin the run here: nothing travelled yet."""
        self._anchor = odom_pose
        self.travelled_mm = 0.0
        self._body_mm = [0.0, 0.0]
        self.nodes_mm = list(self.nominal_mm)
        self.sightings = [[] for _ in self.nominal_mm]
        self.crossing_headings = [[] for _ in self.nominal_mm]
        self.sighting_t = [[] for _ in self.nominal_mm]
        self.sighting_s = [[] for _ in self.nominal_mm]
        self.fixes = {}
        self._last_pose = odom_pose

    @property
    def crab_deg(self) -> float | None:
        """The angle between where the body pointed and where it went over the run, by
        odometry (None before 200 mm): following the tape with a camera turned by some
        angle the body points that much off the tape and slides sideways the whole way."""
        fwd, side = self._body_mm
        if fwd < 200.0:
            return None
        return math.degrees(math.atan2(side, fwd))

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
            h = math.radians(last.phi_deg)
            dx, dy = odom_pose.x - last.x, odom_pose.y - last.y
            along = dx * math.cos(h) + dy * math.sin(h)
            side = -dx * math.sin(h) + dy * math.cos(h)
            if 0.0 <= along <= COAST_MAX_MM and abs(side) <= COAST_SIDE_MM:
                self.travelled_mm += along
        self._last_pose = odom_pose

    def along(self, pose: Pose) -> float:
        """The along-run coordinate of a recent pose, mm: the distance done now less the
        way from that pose to here along the current heading (the tape's direction, as
        the follower holds the body on it)."""
        now = self._last_pose
        assert now is not None
        h = math.radians(now.phi_deg)
        return self.travelled_mm - ((now.x - pose.x) * math.cos(h) + (now.y - pose.y) * math.sin(h))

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
        last = self._last_pose
        if last is not None:                  # the step in the body frame
            dx, dy = odom_pose.x - last.x, odom_pose.y - last.y
            a = math.radians(last.phi_deg + 0.5 * wrap_deg(odom_pose.phi_deg - last.phi_deg))
            fwd = dx * math.cos(a) + dy * math.sin(a)
            self._body_mm[0] += fwd
            self._body_mm[1] += -dx * math.sin(a) + dy * math.cos(a)
            self.travelled_mm += fwd          # along the tape, not along the start heading
        self._last_pose = odom_pose
        crossing = observation_crossing_mm(obs)
        if crossing is None:
            return
        then = odom_pose
        t = exposed if exposed is not None else stamp
        if cfg.latency_compensation and t is not None and self.history is not None:
            then = self.history.at(t) or odom_pose
        s_then = self.along(then)
        node_s = s_then + self._seen(crossing)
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
            self.sighting_t[j].append(t if cfg.latency_compensation
                                      and self.history is not None else None)
            self.sighting_s[j].append(s_then)
            self._place()
            heading = getattr(obs, "crossing_heading_deg", None)
            if heading is not None:
                self.crossing_headings[j].append(then.phi_deg + heading)

    def redelay(self, shift_s: float) -> None:
        """The frames' exposure turned out `shift_s` later than taken (the measured frame
        delay moved): every sighting whose exposure is still in the odometry history is
        placed again from the pose at its new exposure time, and the nodes with them."""
        if self.history is None or not self.config.latency_compensation or shift_s == 0.0:
            return
        oldest = self.history.oldest_t
        moved = False
        for j, times in enumerate(self.sighting_t):
            for i, t in enumerate(times):
                if t is None or oldest is None or t + shift_s < oldest:
                    continue
                pose = self.history.at(t + shift_s)
                assert pose is not None
                d = self.sightings[j][i][1]
                self.sighting_s[j][i] = self.along(pose)
                self.sightings[j][i] = (self.sighting_s[j][i] + self._seen(d), d)
                times[i] = t + shift_s
                moved = True
        if moved:
            self._place()

    def _seen(self, d: float) -> float:
        """A distance seen ahead as the run counts it: corrected by the calibration's
        self-check, at the odometry's scale."""
        return (d if self.correct is None else self.correct(d)) * self.odometry_scale

    def recorrect(self) -> None:
        """The calibration's correction moved: every sighting is placed again."""
        for j, seen in enumerate(self.sightings):
            self.sightings[j] = [(s + self._seen(d), d)
                                 for s, (_, d) in zip(self.sighting_s[j], seen, strict=True)]
        self._place()

    def relocalise(self, j: int, along_mm: float) -> None:
        """Node j is at `along_mm` along the run (another sensor says so: a floor marker
        seen under the robot); it overrides the crossings' placement, and the nodes after
        it that were not seen move with it."""
        if not 0 <= j < len(self.nodes_mm):
            raise IndexError(f"the run has nodes 0..{len(self.nodes_mm) - 1}, not {j}")
        self.fixes[j] = float(along_mm)
        self._place()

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
        for j, at in self.fixes.items():
            self.nodes_mm[j] = at
        shift = 0.0
        for j in range(len(self.nodes_mm)):
            if self.sightings[j] or j in self.fixes:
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
