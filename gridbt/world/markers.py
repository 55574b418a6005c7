"""Node markers: square fiducials (AprilTag 36h11 by default) taped to the floor beside nodes.

A line-guided robot knows which node it is at only by counting crossings; a code at a node
names it. A grid file's `markers:` says which node has which code:

    markers: {A: 0, E: 4}                       # NODE: ID, the defaults for the rest
    markers:                                    # or the long form
      dictionary: apriltag_36h11                # any of DICTIONARIES
      side_mm: 150                              # the black square's side
      offset_mm: [105, 500]                     # marker centre from the node, world mm
      nodes: {A: 0, E: {id: 4, offset_mm: [-70, 300], angle_deg: 90}}

Where a marker lies: its centre at the node's position plus `offset_mm` (world frame, so
a marker beside the edge leaving the node to the north, outside the tape, is seen by a
robot standing on the node facing north); `angle_deg` turns it (0: the code's top edge
faces world +y). A printed marker has a white margin of one cell around the black square
(`MARGIN_CELLS`). Plain values; OpenCV only draws the code (`marker_bitmap`, imported when
asked) for the renderers and the sheet; `gridbt.perception.markers` reads them.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gridbt.config.schema import describe
from gridbt.errors import ConfigError

#: dictionary name -> (OpenCV's cv2.aruco constant name, number of codes)
DICTIONARIES: dict[str, tuple[str, int]] = {
    "apriltag_36h11": ("DICT_APRILTAG_36h11", 587),
    "apriltag_25h9": ("DICT_APRILTAG_25h9", 35),
    "apriltag_16h5": ("DICT_APRILTAG_16h5", 30),
    "aruco_4x4_50": ("DICT_4X4_50", 50),
}
DEFAULT_DICTIONARY = "apriltag_36h11"
DEFAULT_SIDE_MM = 150.0
#: beside the tape leaving the node north, far enough ahead for the camera to see it
DEFAULT_OFFSET_MM = (105.0, 500.0)
#: white cells printed around the black square
MARGIN_CELLS = 1

_ENTRY_KEYS = ("id", "side_mm", "offset_mm", "angle_deg")
_LONG_KEYS = ("dictionary", "side_mm", "offset_mm", "nodes")


@dataclass(frozen=True)
class Marker:
    """One marker on the floor: its code, the node it names and where it lies."""

    node: str
    id: int
    side_mm: float
    offset_mm: tuple[float, float]
    angle_deg: float = 0.0

    def centre_mm(self, node_xy: tuple[float, float]) -> tuple[float, float]:
        """Its centre on the floor for the node at `node_xy` (world mm)."""
        return node_xy[0] + self.offset_mm[0], node_xy[1] + self.offset_mm[1]

    def corners_mm(self, node_xy: tuple[float, float]) -> list[tuple[float, float]]:
        """The black square's corners in world mm, in OpenCV's order (top-left, top-right,
        bottom-right, bottom-left as the code is read; top faces +y turned by angle_deg)."""
        cx, cy = self.centre_mm(node_xy)
        a = math.radians(self.angle_deg)
        c, s = math.cos(a), math.sin(a)
        h = self.side_mm / 2.0
        local = ((-h, h), (h, h), (h, -h), (-h, -h))
        return [(cx + c * x - s * y, cy + s * x + c * y) for x, y in local]


@dataclass(frozen=True)
class MarkerSet:
    """A grid's markers: the dictionary they are drawn from and one marker per node."""

    dictionary: str
    markers: tuple[Marker, ...]

    def __len__(self) -> int:
        return len(self.markers)

    def by_id(self, code: int) -> Marker | None:
        """The marker with this code, or None."""
        return next((m for m in self.markers if m.id == code), None)

    def at(self, node: str) -> Marker | None:
        """The marker of this node, or None."""
        return next((m for m in self.markers if m.node == node), None)


@dataclass(frozen=True)
class PlacedMarker:
    """A marker where it really lies on the floor (the simulator's true node + offset)."""

    dictionary: str
    id: int
    centre_mm: tuple[float, float]
    side_mm: float
    angle_deg: float


def placed(markers: MarkerSet | None, node_xy: Any) -> list[PlacedMarker]:
    """The markers laid beside the nodes at `node_xy(name) -> (x, y)` (true positions)."""
    if markers is None:
        return []
    return [PlacedMarker(markers.dictionary, m.id, m.centre_mm(node_xy(m.node)), m.side_mm,
                         m.angle_deg) for m in markers.markers]


def _num(v: Any, key: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ConfigError(key, f"expected a number, got {describe(v)}")
    return float(v)


def _pair(v: Any, key: str) -> tuple[float, float]:
    if not isinstance(v, list | tuple) or len(v) != 2:
        raise ConfigError(key, f"expected [x, y] in mm, got {describe(v)}")
    return _num(v[0], f"{key}[0]"), _num(v[1], f"{key}[1]")


def _side(v: Any, key: str) -> float:
    side = _num(v, key)
    if not 5.0 <= side <= 2000.0:
        raise ConfigError(key, f"must be 5-2000 mm (got {side:g})")
    return side


def parse_markers(data: Any, nodes: Any, key: str = "markers") -> MarkerSet | None:
    """The `markers:` section of a grid file (None when absent); `nodes` is what node names
    are checked against (anything with `in`). Every problem is a ConfigError naming the key."""
    if data is None:
        return None
    if not isinstance(data, Mapping):
        raise ConfigError(key, f"expected a mapping of node: id, got {describe(data)}")
    if "nodes" in data:
        for k in data:
            if k not in _LONG_KEYS:
                raise ConfigError(f"{key}.{k}", f"unknown key (known: {', '.join(_LONG_KEYS)})")
        entries = data["nodes"]
        if not isinstance(entries, Mapping):
            raise ConfigError(f"{key}.nodes", f"expected a mapping of node: id, got "
                              f"{describe(entries)}")
        path = f"{key}.nodes"
    else:
        entries, path = data, key
    dictionary = data.get("dictionary", DEFAULT_DICTIONARY) if "nodes" in data \
        else DEFAULT_DICTIONARY
    if dictionary not in DICTIONARIES:
        raise ConfigError(f"{key}.dictionary", f"unknown dictionary {dictionary!r} (known: "
                          f"{', '.join(DICTIONARIES)})")
    side = _side(data["side_mm"], f"{key}.side_mm") if "nodes" in data and "side_mm" in data \
        else DEFAULT_SIDE_MM
    offset = _pair(data["offset_mm"], f"{key}.offset_mm") \
        if "nodes" in data and "offset_mm" in data else DEFAULT_OFFSET_MM
    size = DICTIONARIES[dictionary][1]
    out: list[Marker] = []
    seen: dict[int, str] = {}
    for node, entry in entries.items():
        k = f"{path}.{node}"
        if node not in nodes:
            raise ConfigError(k, f"no node {node!r} on this grid")
        m_side, m_offset, angle = side, offset, 0.0
        if isinstance(entry, Mapping):
            for e in entry:
                if e not in _ENTRY_KEYS:
                    raise ConfigError(f"{k}.{e}", f"unknown key (known: {', '.join(_ENTRY_KEYS)})")
            if "id" not in entry:
                raise ConfigError(f"{k}.id", "missing required key")
            code = entry["id"]
            if "side_mm" in entry:
                m_side = _side(entry["side_mm"], f"{k}.side_mm")
            if "offset_mm" in entry:
                m_offset = _pair(entry["offset_mm"], f"{k}.offset_mm")
            if "angle_deg" in entry:
                angle = _num(entry["angle_deg"], f"{k}.angle_deg")
            k = f"{k}.id"
        else:
            code = entry
        if isinstance(code, bool) or not isinstance(code, int) or not 0 <= code < size:
            raise ConfigError(k, f"expected a code 0-{size - 1} of {dictionary}, got "
                              f"{describe(code)}")
        if code in seen:
            raise ConfigError(k, f"code {code} is already node {seen[code]!r}'s")
        seen[code] = str(node)
        out.append(Marker(str(node), code, m_side, m_offset, angle))
    return MarkerSet(str(dictionary), tuple(out))



def marker_bitmap(dictionary: str, code: int, px_per_cell: int = 8,
                  margin_cells: int = MARGIN_CELLS) -> np.ndarray:
    """The printed marker as a float32 image (1 = white paper, 0 = black), the black square
    with `margin_cells` of white around it, `px_per_cell` pixels per cell (OpenCV's
    `cv2.aruco.generateImageMarker`; cached)."""
    return _bitmap(dictionary, code, px_per_cell, margin_cells)


def marker_cells(dictionary: str) -> int:
    """Cells across the black square (the code's bits and its one-cell black border)."""
    import cv2

    return int(cv2.aruco.getPredefinedDictionary(
        getattr(cv2.aruco, DICTIONARIES[dictionary][0])).markerSize) + 2


@functools.lru_cache(maxsize=256)
def _bitmap(dictionary: str, code: int, px_per_cell: int, margin_cells: int) -> np.ndarray:
    import cv2

    cells = marker_cells(dictionary)
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICTIONARIES[dictionary][0]))
    img = cv2.aruco.generateImageMarker(d, code, cells * px_per_cell, borderBits=1)
    pad = margin_cells * px_per_cell
    img = cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    out = (img.astype(np.float32) / 255.0)
    out.setflags(write=False)
    return out


__all__ = ["DEFAULT_DICTIONARY", "DICTIONARIES", "MARGIN_CELLS", "Marker", "MarkerSet",
           "PlacedMarker", "marker_bitmap", "marker_cells", "parse_markers", "placed"]
