"""Grid: named nodes with world positions (mm), directed weighted edges with rules
(speed limits, penalties, classes, closed edges: `gridbt.world.edgerules`), actions at nodes,
and the blocked edges of a run.

Storage is array-based (numpy) so that grids of a million nodes load and plan quickly;
the per-node helpers give a readable view for small grids and the behaviours.
"""

from __future__ import annotations

import copy
import re
import string
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, overload

import numpy as np

from gridbt.errors import InputError
from gridbt.world.edgerules import EdgeRule, EdgeRules
from gridbt.world.markers import MarkerSet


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
        result: np.ndarray = self._cache["mask"]
        return result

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
        result: list[list[tuple[int, float, int]]] = self._cache["adj"]
        return result

    def csr(self, reverse: bool = False) -> Any:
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
