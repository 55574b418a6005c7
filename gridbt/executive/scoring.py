"""Score a simulated run against ground truth, leg by leg: a tick observer of the executive.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from py_trees.common import Status

from gridbt.bt.context import FRAME, LINE
from gridbt.control.geometry import wrap_deg
from gridbt.world.motions import edge_compass

if TYPE_CHECKING:
    from gridbt.executive.loop import Executive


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
    def __call__(self, ex: Executive) -> None:
        if ex.truth is None:
            raise ValueError("LegScorer needs ground truth (run on the simulator)")
        ctx = ex.context
        now = ctx.clock.now() - ex.start_time
        pose = ex.truth()
        sp = ctx.setpoint
        self.samples.append((round(now, 4), pose.x, pose.y, pose.phi_deg, sp.vx, sp.vy,
                             sp.omega))
        for event in ctx.events:
            self._on_event(ex, event, now)
        leg = self._open
        if leg is not None:
            self._count_frames(ex, leg)
            if leg.kind == "edge" and leg.edge is not None:
                a, b = (ex.tape_node(n) for n in leg.edge)
                leg.cross_track_mm.append(signed_offset((pose.x, pose.y), a, b)[1])
            if ex.status != Status.RUNNING:
                self._close(ex, leg, now, ok=False, reason=ex.outcome.reason or "failed")

    def _count_frames(self, ex: Executive, leg: ScoredMotion) -> None:
        frame = FRAME.read(ex.bb)
        if frame is not None and frame.seq != self._frame_seq:
            self._frame_seq = frame.seq
            leg.frames += 1
        line = LINE.read(ex.bb)
        if line is not None and line is not self._line:
            self._line = line
            leg.observations += 1

    def _on_event(self, ex: Executive, event: dict[str, Any], now: float) -> None:
        kind = event["event"]
        if kind == "edge started":
            a, b = event["edge"]
            self._start(ex, ScoredMotion("edge", f"{a}->{b}", now, edge=(a, b)))
        elif kind == "turn started":
            self._start(ex, ScoredMotion("turn", f"{event['turn']} at {event['node']}", now,
                                node=event["node"]))
        elif kind == "edge done" and self._open is not None and self._open.kind == "edge":
            self._open.relocalised = int(event.get("relocalised", 0))
            self._close(ex, self._open, now, ok=True)
        elif kind == "turn done" and self._open is not None and self._open.kind == "turn":
            self._open.aligned = event.get("aligned")
            self._close(ex, self._open, now, ok=True, heading_deg=event.get("heading_deg"))

    def _start(self, ex: Executive, leg: ScoredMotion) -> None:
        if self._open is not None:
            self._close(ex, self._open, leg.t_start, ok=False, reason="interrupted")
        self._open = leg
        self._frame_seq = None  # the leg's skill sees the frame already there as new
        self.legs.append(leg)

    def _close(self, ex: Executive, leg: ScoredMotion, now: float, ok: bool,
               reason: str | None = None, heading_deg: float | None = None) -> None:
        assert ex.truth is not None
        pose = ex.truth()
        leg.t_end, leg.ok, leg.reason = now, ok, reason
        if leg.kind == "edge" and leg.edge is not None:
            a, b = (ex.tape_node(n) for n in leg.edge)
            leg.stop_error_mm, leg.end_lateral_mm = signed_offset((pose.x, pose.y), a, b)
        elif leg.kind == "turn" and heading_deg is not None and leg.node is not None:
            target = self._tape_heading(ex, leg.node, heading_deg)
            leg.heading_error_deg = wrap_deg(pose.phi_deg - target)
        self._open = None

    @staticmethod
    def _tape_heading(ex: Executive, node: str, heading_deg: float) -> float:
        """Direction of the true tape leaving `node` toward `heading_deg`, else the heading."""
        grid = ex.mission.grid
        k = round((heading_deg % 360.0) / 90.0) % 4
        out = np.flatnonzero((grid.src == grid.index[node]) & (edge_compass(grid) == k))
        if not len(out):
            return heading_deg
        (ax, ay), (bx, by) = ex.tape_node(node), ex.tape_node(grid.names[grid.dst[out[0]]])
        return math.degrees(math.atan2(by - ay, bx - ax))
