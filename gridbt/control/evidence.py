"""Arrival evidence: does what the camera saw of a node agree with what was driven?

A run's stop is placed by the crossing tape at its end node, seen a few times on the way
(`RunProgress.sightings`: where each sighting put the node along the run, and how far
ahead it was seen). That placement is trusted only when

- the node's crossing was seen at least `evidence_sightings` times within
  `relocalise_from_mm` (one sighting, far ahead, is one sample of a range error that grows
  with the square of the distance);
- at least `evidence_sightings` of them agree with the placement within
  `evidence_spread_mm`, plus half `evidence_slope` of how much further than the nearest
  they were seen (a wrong calibration or a wrong frame stamp puts every sighting off
  by an amount that grows with the distance and the speed, so they scatter; sightings of
  a sound camera agree within a few mm, and a false crossing in a noisy frame is one
  outlier among them);
- they do not drift with the distance they were seen at by more than `evidence_slope`
  (mm of node per mm of distance: a camera that sits lower or looks further down than
  calibrated, or frames stamped late, sees the node further off the further it is);
- the placement agrees with dead reckoning since the run's previous node (that node's
  placement plus the grid's edge length, at the odometry's scale where a floor marker
  measured it) within `evidence_odometry_mm` plus `evidence_odometry_frac` of the edge
  (odometry's scale and slip, nodes laid off the grid);
- the body went where it pointed, within `evidence_crab_deg` over the run, by odometry
  (`RunProgress.crab_deg`: a camera turned on its mount makes the robot follow the tape
  turned by that angle, sliding sideways, and stop beside the node).

`node_evidence` gathers the figures; `NodeEvidence.unsure` says which test failed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gridbt.control.config import ControlConfig
from gridbt.control.progress import RunProgress


@dataclass(frozen=True)
class NodeEvidence:
    """The figures for one node of a run (mm along the run unless said otherwise)."""

    node: str
    placed_mm: float                 # where the crossings put the node
    reckoned_mm: float               # where dead reckoning from the previous node puts it
    edge_mm: float                   # the grid's length of the edge ending at the node
    sightings: int                   # crossings seen within relocalise_from_mm
    agreeing: int                    # …of them within evidence_spread_mm of the placement
    spread_mm: float | None          # the two nearest sightings' disagreement
    nearest_mm: float | None         # how far ahead the nearest sighting was
    slope: float | None = None       # node estimate against distance seen, mm/mm
    crab_deg: float | None = None    # body heading against direction driven over the run
    unsure: str | None = None        # None: sound; else which test failed, in words

    @property
    def disagreement_mm(self) -> float:
        """Camera against dead reckoning, + = the camera puts the node further along."""
        return self.placed_mm - self.reckoned_mm

    def to_json(self) -> dict[str, Any]:
        def r(v: float | None) -> float | None:
            return None if v is None else round(v, 1)
        return {"node": self.node, "placed_mm": r(self.placed_mm),
                "reckoned_mm": r(self.reckoned_mm), "edge_mm": r(self.edge_mm),
                "sightings": self.sightings, "agreeing": self.agreeing,
                "spread_mm": r(self.spread_mm),
                "nearest_mm": r(self.nearest_mm),
                "slope": None if self.slope is None else round(self.slope, 3),
                "crab_deg": None if self.crab_deg is None else round(self.crab_deg, 2),
                "unsure": self.unsure}

    def detail(self) -> str:
        """One line with the figures, for the mission's `detail`."""
        spread = "-" if self.spread_mm is None else f"{self.spread_mm:.0f} mm"
        return (f"at {self.node}: {self.unsure}; crossing seen {self.sightings}× "
                f"({self.agreeing} agreeing), nearest "
                f"{'-' if self.nearest_mm is None else f'{self.nearest_mm:.0f} mm'} ahead, "
                f"the two nearest {spread} apart, drift "
                f"{'-' if self.slope is None else f'{self.slope:+.2f}'} mm/mm; camera "
                f"{self.disagreement_mm:+.0f} mm against dead reckoning over "
                f"{self.edge_mm:.0f} mm; crab "
                f"{'-' if self.crab_deg is None else f'{self.crab_deg:+.1f}°'}")


def node_evidence(progress: RunProgress, j: int, node: str,
                  config: ControlConfig | None = None, crossing: bool = True) -> NodeEvidence:
    """The evidence for node j of a run (the end of its edge j), judged by `config`.

    `crossing`: is there tape across the line at the node? Where there is none (the end of
    a line of tape) the camera has nothing to place the node by: the stop is dead
    reckoning's, held against nothing, and is not refused for that (the crossing tests
    do not apply; the crab angle does)."""
    cfg = config or progress.config
    edge = progress.lengths_mm[j]
    # on odometry mm: at the scale a floor marker measured along the run, if one did
    # (gridbt.control.relocalise.rescale; odometry 10 % long reads a 1000 mm edge 1100)
    reckoned = progress.start_of(j) + edge * progress.odometry_scale
    seen = sorted((d, s) for s, d in progress.sightings[j] if d <= cfg.relocalise_from_mm)
    spread = abs(seen[0][1] - seen[1][1]) if len(seen) >= 2 else None
    nearest = seen[0][0] if seen else None
    placed = progress.nodes_mm[j]
    # a sighting agrees within the spread, and further out within half the drift allowed
    # (a sound camera's range error grows with the distance)
    agreeing = sum(1 for d, s in seen if abs(s - placed) <= cfg.evidence_spread_mm
                   + 0.5 * cfg.evidence_slope * (d - seen[0][0]))
    unsure: str | None = None
    if not crossing and not seen:
        crab = progress.crab_deg
        if crab is not None and abs(crab) > cfg.evidence_crab_deg:
            unsure = (f"driven {crab:+.1f}° crabwise (> {cfg.evidence_crab_deg:g}°): camera "
                      "yaw off")
        return NodeEvidence(node, placed, reckoned, edge, 0, 0, None, None, None, crab,
                            unsure)
    if len(seen) < cfg.evidence_sightings:
        unsure = ("crossing not seen" if not seen else
                  f"crossing seen {len(seen)}× (at least {cfg.evidence_sightings} needed)")
    elif agreeing < cfg.evidence_sightings:
        unsure = (f"sightings disagree: {agreeing} of {len(seen)} agree with the placement "
                  "(calibration or frame stamps off)")
    slope = _slope(seen)
    crab = progress.crab_deg
    tol = cfg.evidence_odometry_mm + cfg.evidence_odometry_frac * edge
    if unsure is not None:
        pass
    elif slope is not None and abs(slope) > cfg.evidence_slope:
        unsure = (f"sightings drift {slope:+.2f} mm per mm of distance (> "
                  f"{cfg.evidence_slope:g}): camera height or pitch off")
    elif abs(placed - reckoned) > tol:
        unsure = (f"camera and dead reckoning disagree by {placed - reckoned:+.0f} mm "
                  f"(> {tol:.0f})")
    elif crab is not None and abs(crab) > cfg.evidence_crab_deg:
        unsure = (f"driven {crab:+.1f}° crabwise (> {cfg.evidence_crab_deg:g}°): camera "
                  "yaw off")
    return NodeEvidence(node, placed, reckoned, edge, len(seen), agreeing, spread, nearest,
                        slope, crab, unsure)


def _slope(seen: list[tuple[float, float]]) -> float | None:
    """How the node estimates drift with the distance they were seen at (`seen`:
    (distance, estimate)), mm/mm: the median of the slopes between every two sightings at
    least 30 mm of distance apart (Theil-Sen: one false crossing is not a trend); None
    without such a pair."""
    slopes = [(s2 - s1) / (d2 - d1) for i, (d1, s1) in enumerate(seen)
              for d2, s2 in seen[i + 1:] if abs(d2 - d1) >= 30.0]
    return float(np.median(slopes)) if slopes else None
