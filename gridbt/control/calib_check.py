"""The calibration's self-check: the camera's height and pitch error measured from the floor.

Every crossing is seen several times on the way to its node, from ~600 mm ahead down to
the view's near edge. Each sighting puts the node at the distance driven by then plus the
distance the camera saw it at. With a sound calibration they agree; with a camera that
sits higher than calibrated every distance it reports is too short by a factor (the floor
point of a pixel scales with the height), and with one that looks further down than
calibrated the far ones are too long by a growing amount (the range error grows with the
square of the distance): the node estimates drift with the distance seen at. So the
calibration error is the one that makes every node's sightings agree: for each candidate
(height, pitch) error, the pixel row the calibration gave each sighting is seen again by
the moved camera, and the least scatter over every node passed so far is the estimate
(a grid, refined by a parabola). Odometry's scale error does not enter (the sightings of
one node are a few hundred mm apart); a wrong frame delay would, and is measured first
(`gridbt.control.frame_delay`).

The yaw error is the body's crab angle over the runs (following a tape seen turned, the
body points off the tape and slides sideways; `RunProgress.crab_deg`).

`CalibrationCheck.correct(d)` gives a seen distance corrected by the estimate once it is
sharp and within bounds; beyond the bounds the run ends `calibration off`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gridbt.perception.camera import CameraModel

#: the candidates: height error mm (the true camera this much higher), pitch error deg (it
#: looks this much further down)
HEIGHT_MM = np.arange(-80.0, 80.01, 10.0)
PITCH_DEG = np.arange(-10.0, 10.01, 1.0)
#: distances seen at that are tabulated, mm (robot x, on the robot's centre line)
TABLE_MM = np.arange(150.0, 900.01, 5.0)
#: the estimate corrects the floor points once it rests on this many nodes with at least
#: three sightings each
MIN_NODES = 2
#: …and when the sightings agree within this rms at the estimate, mm (a height or pitch
#: error explained: 1.5-3; the bad day's sightings, disturbed otherwise too: ~10)
SOUND_SCATTER_MM = 6.0
#: …and corrects only when the sightings as seen disagree by more than this rms, mm (a
#: sound camera: 8-10; the bad day's tilted mount and nodes laid off: ~13, where height and
#: pitch trade along a valley and a correction does more harm than good; 40 mm high: 18-19)
CORRECT_FROM_MM = 15.0
#: …and stops a run `calibration off` only on this many
OFF_NODES = 4
#: within these it corrects; beyond them the run ends `calibration off`
BOUND_HEIGHT_MM, BOUND_PITCH_DEG = 60.0, 9.0


@dataclass(frozen=True)
class CalibrationEstimate:
    """The running estimate of the calibration's error."""

    height_mm: float | None
    pitch_deg: float | None
    yaw_deg: float | None
    nodes: int
    sightings: int
    scatter_mm: float | None      # the sightings' rms disagreement at the estimate
    raw_scatter_mm: float | None  # …with the calibration as it is
    correcting: bool
    sound: bool = False

    def to_json(self) -> dict[str, Any]:
        def r(v: float | None, n: int = 1) -> float | None:
            return None if v is None else round(float(v), n)
        return {"height_error_mm": r(self.height_mm), "pitch_error_deg": r(self.pitch_deg, 2),
                "yaw_error_deg": r(self.yaw_deg, 2), "nodes": self.nodes,
                "sightings": self.sightings, "scatter_mm": r(self.scatter_mm),
                "raw_scatter_mm": r(self.raw_scatter_mm), "correcting": self.correcting,
                "sound": self.sound}

    def off(self) -> str | None:
        """What to re-measure when a sound estimate is beyond the bounds, else None."""
        if not self.sound or self.nodes < OFF_NODES:
            return None
        out = []
        if self.height_mm is not None and abs(self.height_mm) > BOUND_HEIGHT_MM:
            out.append(f"the camera's height ({self.height_mm:+.0f} mm)")
        if self.pitch_deg is not None and abs(self.pitch_deg) > BOUND_PITCH_DEG:
            out.append(f"the camera's pitch ({self.pitch_deg:+.1f}°)")
        return " and ".join(out) if out else None


class CalibrationCheck:
    """One per mission run: nodes' sightings in (`add_node`), the estimate out."""

    def __init__(self, camera: CameraModel) -> None:
        self.camera = camera
        self._table: np.ndarray | None = None      # (H, P, T): true distance per seen one
        self._nodes: list[tuple[np.ndarray, np.ndarray]] = []
        self._crab: list[tuple[float, float]] = []  # (crab deg, distance driven)
        self._est: tuple[float, float] | None = None
        self._scatter: tuple[float | None, float | None] = (None, None)
        self._edge = False

    def _tabulate(self) -> np.ndarray:
        """For every candidate, the distance ahead a seen distance really was at (made once
        per calibration in a process: ~0.2 s)."""
        if self._table is None:
            key = repr(self.camera.to_data())
            if key not in _TABLES:
                _TABLES.clear()
                _TABLES[key] = _table(self.camera)
            self._table = _TABLES[key]
        return self._table

    def add_node(self, sightings: list[tuple[float, float]]) -> None:
        """A node's sightings: (where the run stood along it, distance seen at), mm."""
        seen = [(s, d) for s, d in sightings if TABLE_MM[0] <= d <= TABLE_MM[-1]]
        if len(seen) < 3:
            return
        arr = np.asarray(seen, dtype=float)
        self._nodes.append((arr[:, 0], arr[:, 1]))
        self._fit()

    def forget(self) -> None:
        """Drop what was gathered (its sightings were placed with a frame delay since found
        wrong: their scatter is the stamps', not the calibration's)."""
        self._nodes, self._est, self._scatter = [], None, (None, None)

    def add_run(self, crab_deg: float | None, driven_mm: float) -> None:
        """A run's crab angle (the body's heading against its way, by odometry)."""
        if crab_deg is not None and driven_mm >= 500.0:
            self._crab.append((crab_deg, driven_mm))

    def _fit(self) -> None:
        if not self._nodes:
            return
        table = self._tabulate()
        nh, npitch = len(HEIGHT_MM), len(PITCH_DEG)
        cost = np.zeros((nh, npitch))
        n = 0
        for s, d in self._nodes:
            true = np.stack([np.interp(d, TABLE_MM, table[i, j])
                             for i in range(table.shape[0]) for j in range(table.shape[1])])
            est = true.reshape(table.shape[0], table.shape[1], -1) + s
            resid = est - np.median(est, axis=2, keepdims=True)
            cost += np.sum(np.minimum(resid ** 2, 30.0 ** 2), axis=2)   # robust: 30 mm
            n += len(s)
        ii, jj = np.unravel_index(int(np.argmin(cost)), cost.shape)
        i, j = int(ii), int(jj)
        # at the grid's edge the sightings disagree in a way no height or pitch explains
        # (stamps, false crossings): no estimate
        self._edge = i in (0, nh - 1) or j in (0, npitch - 1)
        h = float(HEIGHT_MM[i]) + _vertex(cost[:, j], i) * float(HEIGHT_MM[1] - HEIGHT_MM[0])
        p = float(PITCH_DEG[j]) + _vertex(cost[i, :], j) * float(PITCH_DEG[1] - PITCH_DEG[0])
        self._est = (h, p)
        i0 = int(np.argmin(np.abs(HEIGHT_MM)))
        j0 = int(np.argmin(np.abs(PITCH_DEG)))
        self._scatter = (math.sqrt(cost[i, j] / n), math.sqrt(cost[i0, j0] / n))

    def estimate(self) -> CalibrationEstimate:
        yaw = None
        if self._crab:
            w = np.array([m for _, m in self._crab])
            yaw = float(np.sum(np.array([c for c, _ in self._crab]) * w) / np.sum(w))
        h, p = self._est if self._est is not None else (None, None)
        return CalibrationEstimate(h, p, yaw, len(self._nodes),
                                   sum(len(s) for s, _ in self._nodes), self._scatter[0],
                                   self._scatter[1], self.correcting, self.sound)

    @property
    def sound(self) -> bool:
        """Does the estimate rest on enough (MIN_NODES nodes), explain the sightings (at
        most half their scatter and SOUND_SCATTER_MM left) and lie inside the candidates?"""
        sc, raw = self._scatter
        return (self._est is not None and len(self._nodes) >= MIN_NODES and not self._edge
                and sc is not None and raw is not None and sc <= 0.5 * raw
                and sc <= SOUND_SCATTER_MM)

    @property
    def correcting(self) -> bool:
        """Does the estimate correct the floor distances (sound, within bounds)?"""
        raw = self._scatter[1]
        if not self.sound or self._est is None or raw is None or raw < CORRECT_FROM_MM:
            return False
        h, p = self._est
        return abs(h) <= BOUND_HEIGHT_MM and abs(p) <= BOUND_PITCH_DEG

    def correct(self, d_mm: float) -> float:
        """A distance ahead the camera saw, corrected by the estimate (unchanged until it
        corrects)."""
        if not self.correcting or self._est is None:
            return d_mm
        h, p = self._est
        cam = self.camera.moved(pitch_deg=p, shift_mm=(0.0, 0.0, h))
        uv = self.camera.project_many(np.array([[d_mm, 0.0]]))
        out = float(cam.unproject_many(uv)[0, 0])
        return out if math.isfinite(out) else d_mm


#: the tables made so far (one calibration's: a process runs one robot's missions)
_TABLES: dict[str, np.ndarray] = {}


def _table(cam: CameraModel) -> np.ndarray:
    pts = np.column_stack([TABLE_MM, np.zeros_like(TABLE_MM)])
    uv = cam.project_many(pts)
    table = np.full((len(HEIGHT_MM), len(PITCH_DEG), len(TABLE_MM)), np.nan)
    for i, h in enumerate(HEIGHT_MM):
        for j, p in enumerate(PITCH_DEG):
            moved = cam.moved(pitch_deg=float(p), shift_mm=(0.0, 0.0, float(h)))
            table[i, j] = moved.unproject_many(uv)[:, 0]
    table.setflags(write=False)
    return table


def _vertex(c: np.ndarray, i: int) -> float:
    """The parabola's vertex through c[i-1..i+1], in steps from i (0 at an edge)."""
    if 0 < i < len(c) - 1:
        a, b, e = c[i - 1], c[i], c[i + 1]
        curv = a - 2.0 * b + e
        if curv > 0:
            return float(np.clip(0.5 * (a - e) / curv, -0.5, 0.5))
    return 0.0
