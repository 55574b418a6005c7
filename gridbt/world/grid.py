"""Grid: named nodes with world positions (mm), directed weighted edges with rules
(speed limits, penalties, classes, closed edges: `gridbt.world.edgerules`), actions at nodes,
and the blocked edges of a run.

Storage is array-based (numpy) so that grids of a million nodes load and plan quickly;
the per-node helpers give a readable view for small grids and the behaviours.
"""

from __future__ import annotations

import copy
import math
import re
import string
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, overload

import numpy as np

from gridbt.config.schema import describe
from gridbt.config.yamlfile import read_yaml
from gridbt.errors import ConfigError, InputError
from gridbt.world.edgerules import RULE_KEYS, EdgeRule, EdgeRules, parse_classes, parse_rule
from gridbt.world.markers import MarkerSet, parse_markers


@dataclass(frozen=True)
class Edge:
    """A directed edge: weight is the planner's cost, length the tape length in mm."""

    src: str
    dst: str
    weight: float
    length_mm: float


def layout_names(rows: int, cols: int) -> Sequence[str]:
    """Default node names: A, B, C… in reading order from the south-west, else r{row}c{col}."""
    if rows * cols <= 26:
        return list(string.ascii_uppercase[: rows * cols])
    return LayoutNames(rows, cols)


_RC = re.compile(r"r(0|[1-9][0-9]*)c(0|[1-9][0-9]*)")


class LayoutNames(Sequence[str]):
    """The names r{row}c{col} of a rows×cols layout, made when asked for.

    A million-node layout needs no list of a million strings: a name is formatted from its
    index, and an index parsed from its name (`LayoutIndex`).
    """

    def __init__(self, rows: int, cols: int) -> None:
        self.rows, self.cols = rows, cols
        self._parts: tuple[list[str], list[str]] | None = None

    def __len__(self) -> int:
        return self.rows * self.cols

    @overload
    def __getitem__(self, i: int) -> str: ...

    @overload
    def __getitem__(self, i: slice) -> list[str]: ...

    def __getitem__(self, i: int | slice) -> str | list[str]:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(i)
        r, c = divmod(int(i), self.cols)
        return f"r{r}c{c}"

    def __iter__(self) -> Iterator[str]:
        return (f"r{r}c{c}" for r in range(self.rows) for c in range(self.cols))

    def take(self, indices: Iterable[int]) -> list[str]:
        """The names of many indices at once."""
        if self._parts is None:
            self._parts = ([f"r{r}" for r in range(self.rows)],
                           [f"c{c}" for c in range(self.cols)])
        rs, cs = self._parts
        r, c = np.divmod(np.fromiter(indices, dtype=np.int64), self.cols)
        return [rs[a] + cs[b] for a, b in zip(r.tolist(), c.tolist(), strict=True)]

    def __contains__(self, name: object) -> bool:
        return self.find(name) is not None

    def find(self, name: object) -> int | None:
        """Index of `name`, or None when it is not a node of this layout."""
        m = _RC.fullmatch(name) if isinstance(name, str) else None
        if m is None:
            return None
        r, c = int(m.group(1)), int(m.group(2))
        return r * self.cols + c if r < self.rows and c < self.cols else None


class LayoutIndex(Mapping[str, int]):
    """name -> index for `LayoutNames`, computed from the name."""

    def __init__(self, names: LayoutNames) -> None:
        self._names = names

    def __getitem__(self, name: str) -> int:
        i = self._names.find(name)
        if i is None:
            raise KeyError(name)
        return i

    def __contains__(self, name: object) -> bool:
        return self._names.find(name) is not None

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


class Grid:
    """Nodes and directed edges; a grid is never changed once built.

    `cost` is each edge's weight as the file gives it; `weight`, what the planners add up,
    is that plus the edge's `penalty` and the mission's cost for its class
    (`with_rules`). Closed edges (`closed: true`, a mission's `closed_edges`) are never
    planned. Blocked edges belong to a run, not to the grid: `with_blocked(edges)` gives a
    view of the same grid with those edges left out of the planners' arrays too (`csr`,
    `adjacency`, `active_mask`).
    """

    def __init__(
        self,
        name: str,
        names: Sequence[str],
        xy: np.ndarray,
        src: np.ndarray,
        dst: np.ndarray,
        weight: np.ndarray,
        length: np.ndarray | None = None,
        *,
        presorted: bool = False,
        rules: EdgeRules | None = None,
        class_costs: Mapping[str, float] | None = None,
        node_actions: Mapping[str, list[dict[str, Any]]] | None = None,
    ) -> None:
        """Node names and positions (N,2 mm), directed edges as index arrays `src` → `dst`
        with their weights and tape lengths (default: the straight distance). `presorted`
        promises the edges are ordered by (src, dst) (the layout builder's are). `rules`
        are the edges' rules, `class_costs` the cost added per class, `node_actions` the
        file's actions per node (entries as written: `{use:, args:}`)."""
        self.name = name
        self.names: Sequence[str] = names if isinstance(names, LayoutNames) else list(names)
        self.index: Mapping[str, int] = (
            LayoutIndex(self.names) if isinstance(self.names, LayoutNames)
            else {n: i for i, n in enumerate(self.names)})
        self.xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        # int32 indices are what scipy's sparse graphs use: no conversion copies
        idx = np.int32 if len(self.names) < 2**31 else np.int64
        self.src: np.ndarray = np.asarray(src, dtype=idx)
        self.dst: np.ndarray = np.asarray(dst, dtype=idx)
        #: the weights as given; `weight` adds penalties and class costs to them
        self.cost: np.ndarray = np.asarray(weight, dtype=float)
        self.rules = rules
        self.class_costs: dict[str, float] = dict(class_costs or {})
        self.node_actions: dict[str, list[dict[str, Any]]] = dict(node_actions or {})
        self.weight: np.ndarray = self.cost
        self._closed: np.ndarray | None = None
        if rules is not None:
            self.weight = self.cost + rules.penalty + rules.class_cost(self.class_costs)
            self._closed = rules.closed if rules.closed.any() else None
        if length is None:
            length = np.hypot(*(self.xy[self.dst] - self.xy[self.src]).T)
        self.length = np.asarray(length, dtype=float)
        self._blocked: frozenset[tuple[int, int]] = frozenset()
        #: the grid this one is a view of (itself when it is not a view)
        self.base: Grid = self
        self._presorted = presorted
        self._rows: tuple[np.ndarray, np.ndarray | None] | None = None
        self._cache: dict[Any, Any] = {}
        self._views: dict[frozenset[tuple[int, int]], Grid] = {}
        self.source: str | None = None  # the grid file, for error messages
        #: the node markers on the floor (`gridbt.world.markers`), None without
        self.markers: MarkerSet | None = None
        self._slack: float | None = None

    # ----- construction -------------------------------------------------------------
    @classmethod
    def from_layout(
        cls,
        rows: int,
        cols: int,
        spacing_mm: float = 1000.0,
        weights: np.ndarray | None = None,
        names: Sequence[str] | None = None,
        name: str = "grid",
    ) -> Grid:
        """A rows×cols lattice; without `weights` neighbour edges run both ways at length/1000."""
        n = rows * cols
        names = names or layout_names(rows, cols)
        xy = np.empty((n, 2))
        xy[:, 0] = np.tile(np.arange(cols) * float(spacing_mm), rows)
        xy[:, 1] = np.repeat(np.arange(rows) * float(spacing_mm), cols)
        if weights is not None:
            w = np.asarray(weights, dtype=float)
            s, d = np.nonzero(w)
            return cls(name, names, xy, s, d, w[s, d])
        # neighbours in increasing index order (south, west, east, north), so the edge arrays
        # come out sorted by (from, to) and the planners' CSR needs no sort
        idx = np.arange(n, dtype=np.int32).reshape(rows, cols)
        grid_nb = np.full((rows, cols, 4), -1, dtype=np.int32)
        grid_nb[1:, :, 0] = idx[:-1, :]
        grid_nb[:, 1:, 1] = idx[:, :-1]
        grid_nb[:, :-1, 2] = idx[:, 1:]
        grid_nb[:-1, :, 3] = idx[1:, :]
        nb = grid_nb.reshape(n, 4)
        valid = nb >= 0
        src = np.repeat(idx.ravel(), valid.sum(axis=1))
        dst = nb[valid]
        # every edge is one spacing long: one number seen as an array (no memory per edge)
        length = np.broadcast_to(float(spacing_mm), src.shape)
        weight = np.full(src.shape, float(spacing_mm) / 1000.0)
        grid = cls(name, names, xy, src, dst, weight, length, presorted=True)
        grid._slack = 0.0  # neighbours on a lattice: every edge exactly along an axis
        return grid

    @classmethod
    def from_data(cls, data: Any, source: str | None = None) -> Grid:
        """Build a grid from its YAML mapping (layout form or nodes/edges form)."""
        try:
            grid = _parse_grid(data)
            if isinstance(data, dict):
                grid.markers = parse_markers(data.get("markers"), grid.index)
        except ConfigError as exc:
            raise exc.with_source(source) if source else exc from None
        grid.source = source
        return grid

    @classmethod
    def load(cls, path: str | Path) -> Grid:
        """Read a grid file; every problem is a ConfigError naming the file and key."""
        path = Path(path)
        data = read_yaml(path)
        return cls.from_data(data, str(path))

    # ----- lookups ------------------------------------------------------------------
    def __contains__(self, node: object) -> bool:
        return node in self.index

    def __len__(self) -> int:
        return len(self.names)

    def position(self, node: str) -> tuple[float, float]:
        """World position of a node, mm."""
        x, y = self.xy[self.index[node]]
        return float(x), float(y)

    def describe_nodes(self) -> str:
        """'A..I' for a long list, else the names joined."""
        if len(self.names) <= 4:
            return ", ".join(self.names)
        return f"{self.names[0]}..{self.names[-1]}"

    def _structure(self) -> tuple[np.ndarray, np.ndarray | None]:
        """Row pointers of the edges ordered by (from, to), and that order as edge ids
        (None when the edges are stored in it)."""
        if self._rows is None:
            n, src, dst = len(self.names), self.src, self.dst
            order: np.ndarray | None = None
            if not self._presorted and len(src) > 1:
                ahead = (src[1:] > src[:-1]) | ((src[1:] == src[:-1]) & (dst[1:] > dst[:-1]))
                if not bool(ahead.all()):
                    order = np.lexsort((dst, src))
            indptr = np.zeros(n + 1, dtype=np.int64)
            np.cumsum(np.bincount(src, minlength=n), out=indptr[1:])
            self._rows = (indptr, order)
        return self._rows

    def edge_id(self, s: int, d: int) -> int | None:
        """Index into the edge arrays of the edge s→d (node indices), or None."""
        indptr, order = self._structure()
        lo, hi = int(indptr[s]), int(indptr[s + 1])
        ids = np.arange(lo, hi) if order is None else order[lo:hi]
        targets = self.dst[ids]
        pos = int(np.searchsorted(targets, d))
        if pos < len(targets) and targets[pos] == d:
            return int(ids[pos])
        return None

    def names_of(self, indices: Iterable[int]) -> list[str]:
        """The names of node indices, in order (fast for large layouts)."""
        if isinstance(self.names, LayoutNames):
            return self.names.take(indices)
        names = self.names
        return [names[int(i)] for i in indices]

    def edge(self, a: str, b: str) -> Edge | None:
        """The edge a→b, or None when there is none (blocked edges are still returned)."""
        i = self.edge_id(self.index[a], self.index[b])
        if i is None:
            return None
        return Edge(a, b, float(self.weight[i]), float(self.length[i]))

    def edges(self) -> list[Edge]:
        """Every edge (blocked ones included)."""
        return [
            Edge(self.names[s], self.names[d], float(w), float(ln))
            for s, d, w, ln in zip(self.src, self.dst, self.weight, self.length)
        ]

    def out_edges(self, node: str) -> list[Edge]:
        """Edges leaving `node` that are not blocked, in a fixed order."""
        i = self.index[node]
        adj = self.adjacency()
        return [
            Edge(node, self.names[j], w, float(self.length[e])) for j, w, e in adj[i]
        ]

    # ----- rules --------------------------------------------------------------------
    def rule(self, a: str, b: str) -> EdgeRule:
        """The rules of the edge a→b (an unknown edge is a KeyError)."""
        e = self.edge_id(self.index[a], self.index[b])
        if e is None:
            raise KeyError((a, b))
        return self.rules.rule(e) if self.rules is not None else EdgeRule()

    def speed_mm_s(self, cruise_mm_s: float) -> np.ndarray:
        """Per edge: how fast it is driven at cruise speed `cruise_mm_s` (its limits applied)."""
        if self.rules is None:
            return np.broadcast_to(float(cruise_mm_s), self.src.shape)
        return self.rules.speed_mm_s(cruise_mm_s)

    def edge_speed_mm_s(self, a: str, b: str, cruise_mm_s: float) -> float:
        """How fast the edge a→b is driven at cruise speed `cruise_mm_s`."""
        e = self.edge_id(self.index[a], self.index[b])
        if e is None or self.rules is None:
            return float(cruise_mm_s)
        return float(self.rules.speed_mm_s(cruise_mm_s)[e])

    @property
    def closed(self) -> list[tuple[str, str]]:
        """Closed edges, as (from, to) names, sorted."""
        if self._closed is None:
            return []
        ids = np.flatnonzero(self._closed)
        return sorted(zip(self.names_of(self.src[ids]), self.names_of(self.dst[ids]),
                          strict=True))

    def with_rules(self, class_costs: Mapping[str, float] | None = None,
                   closed: Iterable[tuple[str, str]] = ()) -> Grid:
        """This grid with the mission's costs per class and its edges closed for the run
        (name pairs; an unknown edge is an InputError): a new grid, this one unchanged."""
        closed = list(closed)
        if not class_costs and not closed:
            return self
        base = self.base
        rules = base.rules.copy() if base.rules is not None else EdgeRules(len(base.src))
        for a, b in closed:
            e = base.edge_id(base.node_index(a), base.node_index(b))
            if e is None:
                raise InputError(f"grid {base.name} has no edge {a}→{b}")
            rules.closed[e] = True
        grid = Grid(base.name, base.names, base.xy, base.src, base.dst, base.cost, base.length,
                    presorted=base._presorted, rules=rules,
                    class_costs={**base.class_costs, **(class_costs or {})},
                    node_actions=base.node_actions)
        grid.source = base.source
        return grid

    # ----- blocking -----------------------------------------------------------------
    def node_index(self, node: str) -> int:
        """Index of a node; an unknown name is an InputError naming the grid's nodes."""
        try:
            return self.index[node]
        except (KeyError, TypeError):
            raise InputError(f"{node!r} is not a node of grid {self.name} "
                             f"(nodes: {self.describe_nodes()})") from None

    def with_blocked(self, edges: Iterable[tuple[str, str]]) -> Grid:
        """This grid with the directed edges `edges` (name pairs) blocked; the grid itself
        is not changed. Views are kept per set of edges, so a re-plan reuses their arrays."""
        pairs = frozenset((self.node_index(a), self.node_index(b)) for a, b in edges)
        base = self.base
        pairs |= self._blocked
        if pairs == base._blocked:
            return base
        view = base._views.get(pairs)
        if view is None:
            if len(base._views) >= 64:
                base._views.clear()
            view = copy.copy(base)
            view._blocked = pairs
            view._cache = {}
            view._views = {}
            view._rows = base._structure()
            base._views[pairs] = view
        return view

    def is_blocked(self, a: str, b: str) -> bool:
        """Is the edge a→b blocked in this view?"""
        return (self.index[a], self.index[b]) in self._blocked

    @property
    def blocked(self) -> list[tuple[str, str]]:
        """Blocked edges that exist, as (from, to) names, sorted."""
        return sorted((self.names[s], self.names[d]) for s, d in self._blocked
                      if self.edge_id(s, d) is not None)

    # ----- array views for planners -------------------------------------------------
    def active_mask(self) -> np.ndarray:
        """Boolean mask over the edge arrays: True where the edge is neither closed nor blocked."""
        if "mask" not in self._cache:
            mask = (np.ones(len(self.src), dtype=bool) if self._closed is None
                    else ~self._closed)
            for s, d in self._blocked:
                i = self.edge_id(s, d)
                if i is not None:
                    mask[i] = False
            self._cache["mask"] = mask
        return self._cache["mask"]

    def adjacency(self) -> list[list[tuple[int, float, int]]]:
        """Per node: (neighbour, weight, edge id) of unblocked out-edges, sorted by neighbour."""
        if "adj" not in self._cache:
            mask = self.active_mask()
            order = np.lexsort((self.dst, self.src))
            order = order[mask[order]]
            adj: list[list[tuple[int, float, int]]] = [[] for _ in self.names]
            for e, s, d, w in zip(
                order.tolist(),
                self.src[order].tolist(),
                self.dst[order].tolist(),
                self.weight[order].tolist(),
            ):
                adj[s].append((d, w, e))
            self._cache["adj"] = adj
        return self._cache["adj"]

    def csr(self, reverse: bool = False):
        """Weights of unblocked edges as a scipy CSR matrix (row = from), or its transpose."""
        key = "csr_rev" if reverse else "csr"
        if key not in self._cache:
            from scipy.sparse import csr_matrix

            if reverse:  # transposing the forward CSR is ~20x faster than a fresh COO build
                self._cache[key] = self.csr().T.tocsr()
                return self._cache[key]
            n = len(self.names)
            indptr, order = self._structure()
            if order is None and not self._blocked and self._closed is None:
                # stored sorted, nothing left out: the arrays as they are
                self._cache[key] = csr_matrix((self.weight, self.dst, indptr), shape=(n, n))
            else:
                mask = self.active_mask()
                self._cache[key] = csr_matrix(
                    (self.weight[mask], (self.src[mask], self.dst[mask])), shape=(n, n))
        return self._cache[key]

    def edge_slack(self) -> float:
        """The largest sideways step per unit forward of any edge (0 when every edge runs
        exactly along an axis): how far a run of edges in one direction can drift off its
        line."""
        if self._slack is None:
            d = self.xy[self.dst] - self.xy[self.src]
            ax, ay = np.abs(d[:, 0]), np.abs(d[:, 1])
            big = np.maximum(ax, ay)
            ratio = np.divide(np.minimum(ax, ay), big, out=np.zeros_like(big), where=big > 0)
            self._slack = float(ratio.max()) if len(ratio) else 0.0
        return self._slack

    def min_weight_per_mm(self) -> float:
        """The smallest weight/length ratio over edges: scales distance into an admissible bound."""
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(self.length > 0, self.weight / self.length, np.inf)
        return float(ratio.min()) if len(ratio) and np.isfinite(ratio.min()) else 0.0


# ----- parsing ------------------------------------------------------------------------
def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(key, f"expected a number, got {describe(value)}")
    return float(value)


def _positive_int(value: Any, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(key, f"expected a whole number ≥ 1, got {describe(value)}")
    return value


#: Most nodes a `layout:` may have (a 1000×1000 floor); node lists and weight matrices are
#: bounded by the file size (`gridbt.config.yamlfile.MAX_FILE_BYTES`).
MAX_LAYOUT_NODES = 1_000_000


def _parse_grid(data: Any) -> Grid:
    if not isinstance(data, dict):
        raise ConfigError("", f"a grid must be a mapping, got {describe(data)}")
    name = data.get("name", "grid")
    if not isinstance(name, str):
        raise ConfigError("name", f"expected text, got {describe(name)}")
    if "layout" in data:
        return _parse_layout(data, name)
    if "nodes" in data:
        return _parse_nodes(data, name)
    raise ConfigError("", "a grid needs either `layout` or `nodes`")


#: Keys of a grid file besides its form's own (`layout:` or `nodes:`/`edges:`).
COMMON_KEYS = ("name", "edge_classes", "at_nodes", "markers")


def _check_keys(data: dict, form: tuple[str, ...]) -> None:
    known = COMMON_KEYS + form
    for k in data:
        if k not in known:
            raise ConfigError(str(k), f"unknown key (known: {', '.join(sorted(known))})")


def _parse_layout(data: dict, name: str) -> Grid:
    _check_keys(data, ("layout", "names", "weights", "edge_rules"))
    layout = data["layout"]
    if not isinstance(layout, dict):
        raise ConfigError("layout", f"expected a mapping, got {describe(layout)}")
    for k in layout:
        if k not in ("rows", "cols", "spacing_mm"):
            raise ConfigError(f"layout.{k}", "unknown key (known: rows, cols, spacing_mm)")
    for k in ("rows", "cols"):
        if k not in layout:
            raise ConfigError(f"layout.{k}", "missing required key")
    rows = _positive_int(layout["rows"], "layout.rows")
    cols = _positive_int(layout["cols"], "layout.cols")
    if rows * cols > MAX_LAYOUT_NODES:
        raise ConfigError("layout", f"{rows}×{cols} is {rows * cols} nodes; a layout has at "
                          f"most {MAX_LAYOUT_NODES} (1000×1000)")
    spacing = _number(layout.get("spacing_mm", 1000), "layout.spacing_mm")
    if spacing <= 0:
        raise ConfigError("layout.spacing_mm", f"must be greater than 0 (got {spacing:g})")
    n = rows * cols
    names = None
    if "names" in data:
        names = data["names"]
        if not isinstance(names, list) or not all(isinstance(x, str) and x for x in names):
            raise ConfigError("names", "expected a list of node names")
        if len(names) != n:
            raise ConfigError("names", f"expected {n} names for {rows}×{cols}, got {len(names)}")
        if len(set(names)) != n:
            dup = next(x for x in names if names.count(x) > 1)
            raise ConfigError("names", f"duplicate node name {dup!r}")
    weights = None
    if data.get("weights") is not None:
        weights = _parse_matrix(data["weights"], n)
    grid = Grid.from_layout(rows, cols, spacing, weights=weights, names=names, name=name)
    return _with_layout_rules(grid, data)


#: Keys of an `edge_rules:` entry besides the rule keys.
_LAYOUT_RULE_KEYS = ("edge", "both", "one_way")


def _with_layout_rules(grid: Grid, data: dict) -> Grid:
    """The layout grid with the file's `edge_rules`, `edge_classes` and `at_nodes`."""
    classes = parse_classes(data.get("edge_classes"))
    actions = _parse_node_actions(data.get("at_nodes"), grid.index, grid.describe_nodes())
    entries = data.get("edge_rules")
    if entries is None:
        entries = []
    if not isinstance(entries, list):
        raise ConfigError("edge_rules", "expected a list of {edge: [from, to], ...} rules")
    own: dict[int, dict[str, Any]] = {}
    where: dict[int, str] = {}
    drop: set[int] = set()
    for k, entry in enumerate(entries):
        key = f"edge_rules[{k}]"
        if not isinstance(entry, dict):
            raise ConfigError(key, f"expected a mapping like {{edge: [D, G], "
                              f"speed_limit_mm_s: 100}}, got {describe(entry)}")
        for opt in entry:
            if opt not in _LAYOUT_RULE_KEYS and opt not in RULE_KEYS:
                known = ", ".join((*_LAYOUT_RULE_KEYS, *RULE_KEYS))
                raise ConfigError(f"{key}.{opt}", f"unknown key (known: {known})")
        pair = entry.get("edge")
        if not (isinstance(pair, list) and len(pair) == 2):
            raise ConfigError(f"{key}.edge", f"expected [from, to], got {describe(pair)}")
        both = _flag(entry, "both", key)
        one_way = _flag(entry, "one_way", key)
        if both and one_way:
            raise ConfigError(key, "both and one_way cannot both be true")
        rule = parse_rule(entry, key)
        a, b = (_node_of(grid, x, f"{key}.edge") for x in pair)
        e = _edge_of(grid, a, b, f"{key}.edge")
        targets = [e] + ([_edge_of(grid, b, a, f"{key}.edge")] if both else [])
        if one_way:
            back = grid.edge_id(b, a)
            if back is None:
                raise ConfigError(f"{key}.one_way", f"there is no edge {grid.names[b]}→"
                                  f"{grid.names[a]} to take away")
            drop.add(back)
        for t in targets:
            if t in where:
                raise ConfigError(key, f"edge {grid.names[int(grid.src[t])]}→"
                                  f"{grid.names[int(grid.dst[t])]} has a rule already "
                                  f"({where[t]})")
            where[t] = key
            own[t] = rule
    _check_class_use(classes, own)
    clash = drop & own.keys()
    if clash:
        t = min(clash)
        raise ConfigError(where[t], f"edge {grid.names[int(grid.src[t])]}→"
                          f"{grid.names[int(grid.dst[t])]} is taken away by a one_way rule")
    rules = EdgeRules.from_rules(len(grid.src), own, classes)
    if rules is None and not drop and not actions:
        return grid
    keep = np.ones(len(grid.src), dtype=bool)
    keep[list(drop)] = False
    ids = np.flatnonzero(keep)
    return Grid(grid.name, grid.names, grid.xy, grid.src[ids], grid.dst[ids], grid.cost[ids],
                grid.length[ids], presorted=grid._presorted,
                rules=None if rules is None else rules.take(ids), node_actions=actions)


def _flag(opts: Mapping[str, Any], name: str, key: str) -> bool:
    value = opts.get(name, False)
    if not isinstance(value, bool):
        raise ConfigError(f"{key}.{name}", f"expected true or false, got {describe(value)}")
    return value


def _node_of(grid: Grid, name: Any, key: str) -> int:
    i = grid.index.get(name) if isinstance(name, str) else None
    if i is None:
        raise ConfigError(key, f"{describe(name)} is not a node (nodes: {grid.describe_nodes()})")
    return i


def _edge_of(grid: Grid, a: int, b: int, key: str) -> int:
    e = grid.edge_id(a, b)
    if e is None:
        raise ConfigError(key, f"there is no edge {grid.names[a]}→{grid.names[b]}")
    return e


def _check_class_use(classes: Mapping[str, Any], own: Mapping[int, Mapping[str, Any]]) -> None:
    used = {r.get("class") for r in own.values()}
    for name in classes:
        if name not in used:
            raise ConfigError(f"edge_classes.{name}", "no edge has this class")


def _parse_node_actions(data: Any, index: Mapping[str, int],
                        nodes: str) -> dict[str, list[dict[str, Any]]]:
    """`at_nodes: {G: [{use: wait, args: {seconds: 5}}]}`: the shape only (the mission
    checks each entry like its own `behaviours.at_nodes`)."""
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError("at_nodes", f"expected a mapping of node: actions, got "
                          f"{describe(data)}")
    out: dict[str, list[dict[str, Any]]] = {}
    for node, entries in data.items():
        key = f"at_nodes.{node}"
        if not isinstance(node, str) or node not in index:
            raise ConfigError(key, f"{describe(node)} is not a node (nodes: {nodes})")
        if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
            raise ConfigError(key, "expected a list of actions like {use: wait, args: "
                              "{seconds: 2}}")
        out[node] = [dict(e) for e in entries]
    return out


def _parse_matrix(rows_data: Any, n: int) -> np.ndarray:
    if not isinstance(rows_data, list):
        raise ConfigError("weights", "expected a list of rows")
    if len(rows_data) != n:
        raise ConfigError("weights", f"matrix has {len(rows_data)} rows, the grid has {n} nodes")
    out = np.zeros((n, n))
    for i, row in enumerate(rows_data):
        if not isinstance(row, list):
            raise ConfigError(f"weights[{i}]", f"expected a list, got {describe(row)}")
        if len(row) != n:
            raise ConfigError(
                f"weights[{i}]", f"row has {len(row)} entries, the matrix must be {n}×{n}"
            )
        for j, w in enumerate(row):
            w = _number(w, f"weights[{i}][{j}]")
            if w < 0:
                raise ConfigError(f"weights[{i}][{j}]", f"weight must be positive, got {w:g}")
            if i == j and w != 0:
                raise ConfigError(f"weights[{i}][{j}]", "a node cannot have an edge to itself")
            out[i, j] = w
    return out


#: Keys of an edge's options in the `edges:` form besides the rule keys.
_EDGE_OPTION_KEYS = ("both", "length_mm")


def _parse_nodes(data: dict, name: str) -> Grid:
    _check_keys(data, ("nodes", "edges"))
    nodes = data["nodes"]
    if not isinstance(nodes, dict) or not nodes:
        raise ConfigError("nodes", "expected a mapping of name: [x_mm, y_mm]")
    names, xy = [], []
    for node, pos in nodes.items():
        key = f"nodes.{node}"
        if not isinstance(node, str):
            raise ConfigError(key, "node names must be text")
        if not isinstance(pos, list) or len(pos) != 2:
            raise ConfigError(key, f"expected [x_mm, y_mm], got {describe(pos)}")
        names.append(node)
        xy.append((_number(pos[0], key + "[0]"), _number(pos[1], key + "[1]")))
    index = {n: i for i, n in enumerate(names)}
    classes = parse_classes(data.get("edge_classes"))
    edges = data.get("edges")
    if not isinstance(edges, list):
        raise ConfigError("edges", "expected a list of [from, to, weight] rows")
    src: list[int] = []
    dst: list[int] = []
    weight: list[float] = []
    length: list[float] = []
    own: dict[int, dict[str, Any]] = {}
    seen: set[tuple[int, int]] = set()
    for k, row in enumerate(edges):
        key = f"edges[{k}]"
        opts: dict = {}
        if isinstance(row, dict):
            opts = dict(row)
            row = [opts.pop("from", None), opts.pop("to", None), opts.pop("weight", None)]
        elif isinstance(row, list) and len(row) == 4 and isinstance(row[3], dict):
            opts = dict(row[3])
            row = row[:3]
        if not isinstance(row, list) or len(row) != 3:
            raise ConfigError(key, f"expected [from, to, weight], got {describe(row)}")
        for opt in opts:
            if opt not in _EDGE_OPTION_KEYS and opt not in RULE_KEYS:
                known = ", ".join((*_EDGE_OPTION_KEYS, *RULE_KEYS))
                raise ConfigError(f"{key}.{opt}", f"unknown key (known: {known})")
        a, b, w = row
        for end, label in ((a, "from"), (b, "to")):
            if not isinstance(end, str) or end not in index:
                raise ConfigError(
                    key, f"{label} {end!r} is not a node (nodes: {', '.join(names)})"
                )
        if a == b:
            raise ConfigError(key, f"edge from {a!r} to itself")
        w = _number(w, f"{key}.weight")
        if w <= 0:
            raise ConfigError(f"{key}.weight", f"weight must be positive, got {w:g}")
        both = _flag(opts, "both", key)
        rule = parse_rule(opts, key)
        ln = opts.get("length_mm")
        pa, pb = xy[index[a]], xy[index[b]]
        ln = math.dist(pa, pb) if ln is None else _number(ln, f"{key}.length_mm")
        if ln <= 0:
            raise ConfigError(f"{key}.length_mm", "edge length must be positive")
        pairs = [(index[a], index[b])] + ([(index[b], index[a])] if both else [])
        for s, d in pairs:
            if (s, d) in seen:
                raise ConfigError(key, f"duplicate edge {names[s]}→{names[d]}")
            seen.add((s, d))
            if rule:
                own[len(src)] = rule
            src.append(s)
            dst.append(d)
            weight.append(w)
            length.append(ln)
    _check_class_use(classes, own)
    actions = _parse_node_actions(data.get("at_nodes"), index, ", ".join(names))
    return Grid(name, names, np.array(xy), np.array(src, dtype=np.int64),
                np.array(dst, dtype=np.int64), np.array(weight), np.array(length),
                rules=EdgeRules.from_rules(len(src), own, classes), node_actions=actions)


# ----- writing --------------------------------------------------------------------------
def _plain(x: float) -> float | int:
    """A number as YAML shows it best: 1000 rather than 1000.0."""
    return int(x) if float(x).is_integer() and abs(x) < 2**53 else float(x)


def grid_data(grid: Grid) -> dict[str, Any]:
    """The grid as a `nodes:`/`edges:` mapping that `Grid.from_data` reads back into the
    same nodes, edges, weights, lengths and rules (pairs alike both ways become one
    `both: true` row; class rules are written on each edge)."""
    names = list(grid.names)
    nodes = {n: [_plain(x), _plain(y)] for n, (x, y) in zip(names, grid.xy.tolist(),
                                                             strict=True)}
    rows: list[list[Any]] = []
    done: set[int] = set()
    for e in range(len(grid.src)):
        if e in done:
            continue
        s, d = int(grid.src[e]), int(grid.dst[e])
        rule = grid.rules.rule(e) if grid.rules is not None else EdgeRule()
        opts = rule.as_options()
        straight = math.dist(grid.xy[s], grid.xy[d])
        ln = float(grid.length[e])
        if abs(ln - straight) > 1e-6 * max(1.0, straight):
            opts["length_mm"] = _plain(ln)
        back = grid.edge_id(d, s)
        if back is not None and back not in done and back > e and \
                grid.cost[back] == grid.cost[e] and grid.length[back] == grid.length[e] and \
                (grid.rules.rule(back) if grid.rules is not None else EdgeRule()) == rule:
            opts = {"both": True, **opts}
            done.add(back)
        done.add(e)
        row: list[Any] = [names[s], names[d], _plain(float(grid.cost[e]))]
        rows.append(row + [opts] if opts else row)
    out: dict[str, Any] = {"name": grid.name, "nodes": nodes, "edges": rows}
    if grid.node_actions:
        out["at_nodes"] = {n: [dict(a) for a in acts] for n, acts in grid.node_actions.items()}
    return out
