"""Re-localising a run's node count from a node marker.

`RunProgress` counts nodes by the crossings it sees near where it expects them; with
odometry that drifts far enough, a crossing is taken for the wrong node and the count is
off by one or more. A node marker names its node: `relocalise` compares where the marker
puts node j of the run (along-run mm) with the count, and when the count puts another
node k there moves every node estimate of the run by whole nodes (node j to where node k
was placed, when that is within the crossing window of the marker's place, else to the
marker's place) and drops the crossing sightings made on the wrong count. The marker
mostly fixes only the count: the crossings (a few mm) place a node better than the marker
does (tens of mm from a moving robot), but dead reckoning far from the last crossing
places it worse. `rescale` measures the odometry's scale along the run
from the marked node's place (the run began at a node, so one marker gives it) and
expects the nodes after it at that spacing, so that their crossings fall in the window
where they count, and the crossings seen ahead at that scale (what is left to drive after
the last sighting is driven on odometry: 20 % long stops 50 mm short from 250 mm).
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
    if counted == j and abs(node_s - nodes[j]) <= tolerance_mm:
        return None
    # whole nodes: node j takes the place the count gave node `counted` (a crossing's, a
    # few mm, or reckoned a little way from one; the marker's own is tens of mm from a
    # moving robot) when that agrees with the marker within the crossing window; further
    # off, the count's place carries the odometry's drift since its last crossing (20 %
    # long over five edges: a metre, less the whole nodes, 270 mm: past the window, so no
    # crossing ahead would count), and the marker's place is the better one
    window = progress.config.relocalise_window_mm
    whole = counted != j and abs(nodes[counted] - node_s) <= window
    shift = nodes[counted] - nodes[j] if whole else node_s - nodes[j]
    progress.nominal_mm = [n + shift for n in progress.nominal_mm]
    progress.nodes_mm = [n + shift for n in nodes]
    # the sightings start afresh, with everything kept beside them (their exposure times
    # and where the run stood), so a later re-correction or re-delay finds them in step
    progress.sightings = [[] for _ in nodes]
    progress.crossing_headings = [[] for _ in nodes]
    progress.sighting_t = [[] for _ in nodes]
    progress.sighting_s = [[] for _ in nodes]
    return Relocalisation(j, counted, shift)


def rescale(progress: RunProgress, j: int, node_s: float, grid_mm: list[float]) -> float | None:
    """The odometry's scale along the run from a marker: node j (`grid_mm[j]` from the run's
    start on the grid) seen at along-run `node_s`; the nodes after j are expected that many
    odometry mm apart from now on (those not yet seen by their crossing). The scale, or
    None when node j is too near the start (under two edges) to measure it."""
    if j < 1 or grid_mm[j] <= 0:
        return None
    scale = node_s / grid_mm[j]
    if not 0.5 <= scale <= 2.0:
        return None
    progress.odometry_scale = scale
    base = progress.nodes_mm[j]
    for i in range(j + 1, len(progress.nodes_mm)):
        expected = base + (grid_mm[i] - grid_mm[j]) * scale
        shift = progress.nodes_mm[i] - progress.nominal_mm[i]
        progress.nominal_mm[i] = expected - shift if progress.sightings[i] else expected
        if not progress.sightings[i]:
            progress.nodes_mm[i] = expected
    return scale


__all__ = ["Relocalisation", "relocalise", "rescale"]
