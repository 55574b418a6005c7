"""Score a simulated run against ground truth: tick observers of the executive.

`GroundTruth` is the run's own scorer (the runner gives it to the executive when the robot
is simulated): on every tick record it asks the simulator where the robot really is, and
measures the cross-track to the true tape, how far from each stop the robot stood and, on
the end record, where the robot came to rest (`final_error_mm`, `final_heading_error_deg`).
Its figures go into the trace record and the summary; the tick loop knows nothing of them.

`LegScorer` watches the events the skills emit ("edge started", "edge done", "turn
started", "turn done", ...) and, between them, where the simulated robot really is. Each
driven edge and each turn becomes a `ScoredMotion`: cross-track error on every tick (signed
distance from the true tape, + = left of it), stop error at the end node (along the
edge, + = past it), heading error after a turn (against the true tape leaving the node
in the new heading, else the nominal heading), frames seen and observed. Benchmarks and
closed-loop tests read the legs; nothing in the run reads them back.

    scorer = LegScorer()
    run_mission(mission, RunOptions(observers=[scorer]))
    scorer.legs[0].rms_mm

Both read only the `TickRecord` (record.py), never the executive.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
from py_trees.common import Status

from gridbt.control.geometry import wrap_deg
from gridbt.hw.interfaces import Pose
from gridbt.world.grid import Grid
from gridbt.world.motions import edge_compass

if TYPE_CHECKING:
    from gridbt.executive.record import TickRecord


def _round(v: float, nd: int = 2) -> float:
    return round(float(v), nd)


def _wrap(a: float) -> float:
    """An angle in degrees wrapped to [-180, 180) (the trace's errors)."""
    return (a + 180.0) % 360.0 - 180.0


def point_line_distance(p: tuple[float, float], a: tuple[float, float],
                        b: tuple[float, float]) -> float:
    """Distance from p to the infinite line through a and b (mm)."""
    (ax, ay), (bx, by), (px, py) = a, b, p
    dx, dy = bx - ax, by - ay
    norm = math.hypot(dx, dy)
    if norm == 0:
        return math.hypot(px - ax, py - ay)
    return abs(dx * (py - ay) - dy * (px - ax)) / norm


class GroundTruth:
    """The simulator's ground truth of one run, measured from its tick records (module doc).

    `truth` gives the true pose now, `tape_node` where a node's tape really lies (the grid's
    nodes are not exactly where the file says), `settle` lets the robot come to rest and
    gives its pose then (None: the end is measured where the robot is), `now` is the run's
    clock (how long coming to rest took).
    """

    def __init__(self, grid: Grid, truth: Callable[[], Pose],
                 tape_node: Callable[[str], tuple[float, float]] | None = None,
                 settle: Callable[[], Pose] | None = None,
                 now: Callable[[], float] | None = None) -> None:
        self.grid = grid
        self.truth = truth
        self.settle = settle
        self.now = now
        #: the true tape position of every node (read-only; the records carry it)
        self.tape: Mapping[str, tuple[float, float]] = MappingProxyType(
            {n: (tape_node or grid.position)(n) for n in grid.names})
        #: true positions, one per tick, and the heading of the last
        self.path: list[tuple[float, float]] = []
        self.truth_phi_deg: float | None = None
        #: cross-track to the true tape on every tick driven on an edge (mm), and per tick
        #: aligned with the executive's `times` (NaN off an edge)
        self.cross_track: list[float] = []
        self.cross_track_at: list[float] = []
        #: per stop number: the true error there (error_mm, heading_error_deg)
        self.arrivals: dict[int, dict[str, Any]] = {}
        #: `final_error_mm` and `final_heading_error_deg` once measured at rest, and when and
        #: where the robot came to rest
        self.final_truth: dict[str, float] = {}
        self.rest: dict[str, Any] = {}

    def score(self, rec: TickRecord) -> tuple[Pose, dict[str, Any]]:
        """The true pose at this tick and the trace keys it adds (truth; at the end the
        error at rest). Raises what the probe raises (the executive ends the mission)."""
        pose = self.truth()
        d = math.nan
        if rec.edge is not None and rec.status == Status.RUNNING:
            d = point_line_distance((pose.x, pose.y), self.tape[rec.edge[0]],
                                    self.tape[rec.edge[1]])
        self.cross_track_at.append(d)
        self.path.append((pose.x, pose.y))
        self.truth_phi_deg = pose.phi_deg
        if not math.isnan(d):
            self.cross_track.append(d)
        for ev in rec.events:
            if ev.get("event") == "stop reached":
                self._arrival(rec, int(ev["stop"]), pose)
        keys: dict[str, Any] = {"truth": [_round(pose.x), _round(pose.y)],
                                "truth_phi_deg": _round(pose.phi_deg)}
        if rec.status != Status.RUNNING and not self.final_truth:
            self._at_rest(rec)
            keys.update(self.final_truth)
            keys["rest"] = self.rest
        return pose, keys

    def _arrival(self, rec: TickRecord, number: int, pose: Pose) -> None:
        stop = rec.mission.destinations[number - 1]
        nx, ny = self.tape[stop.node]
        got: dict[str, Any] = {"error_mm": _round(math.hypot(pose.x - nx, pose.y - ny), 1)}
        if stop.heading is not None:
            got["heading_error_deg"] = _round(_wrap(pose.phi_deg - stop.heading), 2)
        got["measured_by"] = "truth"
        self.arrivals[number] = got

    def _at_rest(self, rec: TickRecord) -> None:
        """Once the robot has stopped moving: how far from the true goal node it stands and
        how far off the heading it meant to have."""
        before = self.now() if self.now is not None else 0.0
        pose = self.settle() if self.settle is not None else self.truth()
        settled = (self.now() - before) if self.now is not None else 0.0
        goal = rec.mission.goal
        gx, gy = self.tape[goal.node]
        want = self.tape_heading(goal.node, float(goal.heading) if goal.heading is not None
                                 else rec.heading)
        d = _wrap(pose.phi_deg - want)
        self.final_truth = {"final_error_mm": _round(math.hypot(pose.x - gx, pose.y - gy), 1),
                            "final_heading_error_deg": _round(d, 2)}
        self.rest = {"t": _round(rec.t + settled, 3), "truth": [_round(pose.x), _round(pose.y)],
                     "truth_phi_deg": _round(pose.phi_deg)}

    def tape_heading(self, node: str, want: float) -> float:
        """The direction of the tape really laid at `node` nearest the compass heading
        `want`; `want` where no tape leaves within 45° of it."""
        grid = self.grid
        x0, y0 = grid.position(node)
        tx, ty = self.tape[node]
        best, best_d = want, 45.0
        for e in grid.out_edges(node):
            x1, y1 = grid.position(e.dst)
            ux, uy = self.tape[e.dst]
            nominal = math.degrees(math.atan2(y1 - y0, x1 - x0))
            true = math.degrees(math.atan2(uy - ty, ux - tx))
            for flip in (0.0, 180.0):
                d = abs(wrap_deg(nominal + flip - want))
                if d < best_d:
                    best, best_d = true + flip, d
        return best


@dataclass
class ScoredMotion:
    """One driven edge or turn of a run, measured against ground truth."""

    kind: str                               # "edge" or "turn"
    name: str                               # "A->D" or "R at G"
    t_start: float
    t_end: float | None = None
    ok: bool = False
    reason: str | None = None
    cross_track_mm: list[float] = field(default_factory=list)
    stop_error_mm: float | None = None      # along the edge at the end, + = past the node
    end_lateral_mm: float | None = None     # cross-track at the end, + = left of the tape
    heading_error_deg: float | None = None  # true heading after a turn minus the intended one
    relocalised: int = 0                    # crossings that corrected the edge's length
    aligned: bool | None = None
    frames: int = 0                         # new camera frames while the leg ran
    observations: int = 0                   # line observations made of them
    edge: tuple[str, str] | None = None
    node: str | None = None

    @property
    def duration_s(self) -> float:
        """How long the leg took (clock s)."""
        return (self.t_end if self.t_end is not None else self.t_start) - self.t_start

    @property
    def rms_mm(self) -> float | None:
        """Cross-track RMS over the leg's ticks, mm."""
        ct = self.cross_track_mm
        return math.sqrt(sum(c * c for c in ct) / len(ct)) if ct else None

    @property
    def max_mm(self) -> float | None:
        """Largest |cross-track| over the leg's ticks, mm."""
        return max(abs(c) for c in self.cross_track_mm) if self.cross_track_mm else None


def signed_offset(p: tuple[float, float], a: tuple[float, float],
                  b: tuple[float, float]) -> tuple[float, float]:
    """(along, across) of point p relative to the line a→b: along from b (+ = past b),
    across + = left of the direction a→b, mm."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    n = math.hypot(dx, dy) or 1e-9
    ux, uy = dx / n, dy / n
    px, py = p[0] - b[0], p[1] - b[1]
    return px * ux + py * uy, ux * py - uy * px


class LegScorer:
    """A tick observer that turns a simulated run into scored `ScoredMotion`s (module doc).

    `samples` holds one row per tick: (t, true x, y, heading, set-point vx, vy, omega).
    """

    def __init__(self) -> None:
        self.legs: list[ScoredMotion] = []
        self.samples: list[tuple[float, ...]] = []
        self._open: ScoredMotion | None = None
        self._frame_seq: int | None = None
        self._line: Any = None

    # ----- the observer ---------------------------------------------------------------
    def __call__(self, rec: TickRecord) -> None:
        pose, tape = rec.truth, rec.tape
        if pose is None or tape is None:
            raise ValueError("LegScorer needs ground truth (run on the simulator)")
        now = rec.t
        sp = rec.setpoint
        self.samples.append((round(now, 4), pose.x, pose.y, pose.phi_deg, sp.vx, sp.vy,
                             sp.omega))
        for event in rec.events:
            self._on_event(rec, event, now)
        leg = self._open
        if leg is not None:
            self._count_frames(rec, leg)
            if leg.kind == "edge" and leg.edge is not None:
                a, b = (tape[n] for n in leg.edge)
                leg.cross_track_mm.append(signed_offset((pose.x, pose.y), a, b)[1])
            if rec.status != Status.RUNNING:
                self._close(rec, leg, now, ok=False, reason=rec.reason or "failed")

    def _count_frames(self, rec: TickRecord, leg: ScoredMotion) -> None:
        frame = rec.frame
        if frame is not None and frame.seq != self._frame_seq:
            self._frame_seq = frame.seq
            leg.frames += 1
        line = rec.line
        if line is not None and line is not self._line:
            self._line = line
            leg.observations += 1

    def _on_event(self, rec: TickRecord, event: Mapping[str, Any], now: float) -> None:
        kind = event["event"]
        if kind == "edge started":
            a, b = event["edge"]
            self._start(rec, ScoredMotion("edge", f"{a}->{b}", now, edge=(a, b)))
        elif kind == "turn started":
            self._start(rec, ScoredMotion("turn", f"{event['turn']} at {event['node']}", now,
                                node=event["node"]))
        elif kind == "edge done" and self._open is not None and self._open.kind == "edge":
            self._open.relocalised = int(event.get("relocalised", 0))
            self._close(rec, self._open, now, ok=True)
        elif kind == "turn done" and self._open is not None and self._open.kind == "turn":
            self._open.aligned = event.get("aligned")
            self._close(rec, self._open, now, ok=True, heading_deg=event.get("heading_deg"))

    def _start(self, rec: TickRecord, leg: ScoredMotion) -> None:
        if self._open is not None:
            self._close(rec, self._open, leg.t_start, ok=False, reason="interrupted")
        self._open = leg
        self._frame_seq = None  # the leg's skill sees the frame already there as new
        self.legs.append(leg)

    def _close(self, rec: TickRecord, leg: ScoredMotion, now: float, ok: bool,
               reason: str | None = None, heading_deg: float | None = None) -> None:
        pose, tape = rec.truth, rec.tape
        assert pose is not None and tape is not None
        leg.t_end, leg.ok, leg.reason = now, ok, reason
        if leg.kind == "edge" and leg.edge is not None:
            a, b = (tape[n] for n in leg.edge)
            leg.stop_error_mm, leg.end_lateral_mm = signed_offset((pose.x, pose.y), a, b)
        elif leg.kind == "turn" and heading_deg is not None and leg.node is not None:
            target = self._tape_heading(rec, leg.node, heading_deg)
            leg.heading_error_deg = wrap_deg(pose.phi_deg - target)
        self._open = None

    @staticmethod
    def _tape_heading(rec: TickRecord, node: str, heading_deg: float) -> float:
        """Direction of the true tape leaving `node` toward `heading_deg`, else the heading."""
        grid, tape = rec.mission.grid, rec.tape
        assert tape is not None
        k = round((heading_deg % 360.0) / 90.0) % 4
        out = np.flatnonzero((grid.src == grid.index[node]) & (edge_compass(grid) == k))
        if not len(out):
            return heading_deg
        (ax, ay), (bx, by) = tape[node], tape[grid.names[grid.dst[out[0]]]]
        return math.degrees(math.atan2(by - ay, bx - ax))
