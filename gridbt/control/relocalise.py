"""Re-localising a run's node count from a node marker.

`RunProgress` counts nodes by the crossings it sees near where it expects them; with
odometry that drifts far enough, a crossing is taken for the wrong node and the count is
off by one or more. A node marker names its node: `relocalise` compares where the marker
puts node j of the run (along-run mm) with the count, and when the count puts another
node there (or node j more than `tolerance_mm` away) moves every node estimate of the run
by the difference and drops the crossing sightings made on the wrong count (the next
crossings refine the marked place again). The marker only fixes the count: when the
count agrees, the crossings (a few mm) place the node better than the marker (~15 mm).
"""

from __future__ import annotations

from dataclasses import dataclass

from gridbt.control.progress import RunProgress


@dataclass(frozen=True)
class Relocalisation:
    """What a marker changed: the node index it named, the one the count had there, and
    how far every node estimate moved (mm)."""

    marked: int
    counted: int
    shift_mm: float


def relocalise(progress: RunProgress, j: int, node_s: float,
               tolerance_mm: float) -> Relocalisation | None:
    """A marker says node j of the run lies at along-run `node_s` mm; None when the count
    agrees (the node nearest `node_s` is j, within `tolerance_mm`), else re-localise."""
    nodes = progress.nodes_mm
    counted = min(range(len(nodes)), key=lambda i: abs(nodes[i] - node_s))
    shift = node_s - nodes[j]
    if counted == j and abs(shift) <= tolerance_mm:
        return None
    progress.nominal_mm = [n + shift for n in progress.nominal_mm]
    progress.nodes_mm = [n + shift for n in nodes]
    progress.sightings = [[] for _ in nodes]
    progress.crossing_headings = [[] for _ in nodes]
    return Relocalisation(j, counted, shift)


__all__ = ["Relocalisation", "relocalise"]
