"""Route -> motions: S (follow one edge), L / R (90° in place), U (180°), from node positions.

Headings are world degrees counter-clockwise from east (E = 0, N = 90, W = 180, S = 270).
Edges must be axis-aligned within AXIS_TOL_DEG (taped grids are laid by hand); a diagonal
edge or a heading that is not a compass direction is an InputError naming it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gridbt.errors import ConfigError, InputError, PlanningError
from gridbt.world.grid import Grid

#: Largest deviation from a compass direction still taken as that direction, degrees.
AXIS_TOL_DEG = 10.0
#: Compass headings by index: 0 = E, 1 = N, 2 = W, 3 = S (index × 90°).
COMPASS = ("E", "N", "W", "S")
#: Turn letter by number of quarter turns counter-clockwise (0 = none).
TURNS = {1: "L", 2: "U", 3: "R"}
#: Rotation of each turn letter, degrees counter-clockwise.
TURN_DEG = {"L": 90.0, "R": -90.0, "U": 180.0}


@dataclass(frozen=True)
class Motion:
    """One motion: kind S/L/R/U, where it starts, the edge it follows (S only), headings."""

    kind: str
    node: str | None
    edge: tuple[str, str] | None
    heading_before: float
    heading_after: float


@dataclass(frozen=True)
class Motions:
    """The motions of a route and the heading after each one."""

    items: list[Motion]

    @property
    def motions(self) -> list[str]:
        """Motion letters in order, e.g. ['S', 'S', 'R', 'S', 'S']."""
        return [m.kind for m in self.items]

    @property
    def headings(self) -> list[float]:
        """World heading (degrees) after each motion."""
        return [m.heading_after for m in self.items]

    def turn_quarters(self) -> int:
        """Total number of 90° turns (a U counts two)."""
        return sum({"L": 1, "R": 1, "U": 2}.get(m.kind, 0) for m in self.items)


def compass_index(deg: float, what: str = "heading") -> int:
    """Index into COMPASS of a heading within AXIS_TOL_DEG of a compass direction."""
    if not math.isfinite(deg):
        raise InputError(f"{what} {deg} is not a number of degrees")
    q = (deg % 360.0) / 90.0
    k = int(round(q)) % 4
    off = abs(q - round(q)) * 90.0
    if off > AXIS_TOL_DEG:
        raise InputError(f"{what} {deg % 360.0:g}° is not a compass direction (N, E, S, W "
                         f"within {AXIS_TOL_DEG:g}°); only 90° turns are supported")
    return k


def edge_compass(grid: Grid) -> np.ndarray:
    """Compass index per edge of the grid's edge arrays, or -1 for a diagonal edge."""
    d = grid.xy[grid.dst] - grid.xy[grid.src]
    deg = np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 360.0
    q = deg / 90.0
    k = np.rint(q).astype(np.int64) % 4
    off = np.abs(q - np.rint(q)) * 90.0
    k[(off > AXIS_TOL_DEG) | ~np.any(d != 0, axis=1)] = -1
    result: np.ndarray = k
    return result


def diagonal_error(grid: Grid, e: int) -> ConfigError:
    """The one-line error for a non-axis-aligned edge (by edge id), naming the grid file.

    Key `edges` of the grid file when the grid came from one, else `grid.edges` of the
    mission (the caller adds the mission file).
    """
    a, b = grid.names[grid.src[e]], grid.names[grid.dst[e]]
    (xa, ya), (xb, yb) = grid.position(a), grid.position(b)
    deg = math.degrees(math.atan2(yb - ya, xb - xa)) % 360.0
    source = getattr(grid, "source", None)
    return ConfigError("edges" if source else "grid.edges",
                       f"edge {a}→{b} runs at {deg:g}°, not along a compass direction (within "
                       f"{AXIS_TOL_DEG:g}°); diagonal edges cannot be driven: tape runs "
                       "north–south or east–west (see docs/grids.md)", source)


def quarters(from_k: int, to_k: int) -> int:
    """Counter-clockwise quarter turns from compass index from_k to to_k (0..3)."""
    return (to_k - from_k) % 4


def route_motions(
    grid: Grid,
    route: list[str],
    start_heading_deg: float,
    goal_heading_deg: float | None = None,
    *,
    at: str | None = None,
) -> Motions:
    """Motions for a robot at route[0] facing start_heading_deg (`at`: node of an empty route)."""
    for node in route:
        if node not in grid:
            raise InputError(f"route: {node!r} is not a node of grid {grid.name}")
    k = compass_index(start_heading_deg, "start heading")
    items: list[Motion] = []

    def turn_to(new_k: int, node: str | None) -> None:
        nonlocal k
        q = quarters(k, new_k)
        if q:
            items.append(Motion(TURNS[q], node, None, k * 90.0, new_k * 90.0))
        k = new_k

    for a, b in zip(route[:-1], route[1:], strict=True):
        e = grid.edge_id(grid.index[a], grid.index[b])
        if e is None:
            raise PlanningError(f"route: grid {grid.name} has no edge {a}→{b}")
        ek = int(edge_compass_one(grid, e))
        if ek < 0:
            raise diagonal_error(grid, e)
        turn_to(ek, a)
        items.append(Motion("S", a, (a, b), k * 90.0, k * 90.0))
    if goal_heading_deg is not None:
        turn_to(compass_index(goal_heading_deg, "goal heading"), route[-1] if route else at)
    return Motions(items)


def edge_compass_one(grid: Grid, e: int) -> int:
    """Compass index of one edge (by edge id), or -1 when it is diagonal."""
    (xa, ya), (xb, yb) = grid.xy[grid.src[e]], grid.xy[grid.dst[e]]
    if xa == xb and ya == yb:
        return -1
    q = (math.degrees(math.atan2(yb - ya, xb - xa)) % 360.0) / 90.0
    if abs(q - round(q)) * 90.0 > AXIS_TOL_DEG:
        return -1
    return int(round(q)) % 4
