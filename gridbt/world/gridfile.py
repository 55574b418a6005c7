"""Grid files: reading the two forms (`layout:` and `nodes:`/`edges:`), each key checked
with a ConfigError that names it, and writing a grid back as a `nodes:`/`edges:` mapping.

The grid model (`gridbt.world.grid.Grid`) knows nothing of files; this module builds it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gridbt.config.schema import closest_key, describe, unknown_key
from gridbt.config.yamlfile import read_yaml
from gridbt.errors import ConfigError
from gridbt.world.edgerules import RULE_KEYS, EdgeRule, EdgeRules, parse_classes, parse_rule
from gridbt.world.grid import Grid


def grid_from_data(data: Any, source: str | None = None) -> Grid:
    """Build a grid from its YAML mapping (layout form or nodes/edges form)."""
    try:
        grid = _parse_grid(data)
    except ConfigError as exc:
        raise exc.with_source(source) if source else exc from None
    grid.source = source
    return grid


def load_grid(path: str | Path) -> Grid:
    """Read a grid file; every problem is a ConfigError naming the file and key."""
    path = Path(path)
    data = read_yaml(path)
    return grid_from_data(data, str(path))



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
    for k in data:  # `layuot:` is a misspelt form, not a missing one
        if closest_key(str(k), ("layout", "nodes")):
            raise unknown_key(str(k), k, ("layout", "nodes", *COMMON_KEYS), "docs/grids.md")
    raise ConfigError("", "a grid needs either `layout` or `nodes`")


#: Keys of a grid file besides its form's own (`layout:` or `nodes:`/`edges:`).
COMMON_KEYS = ("name", "edge_classes", "at_nodes")


def _check_keys(data: dict, form: tuple[str, ...]) -> None:
    known = COMMON_KEYS + form
    for k in data:
        if k not in known:
            raise unknown_key(str(k), k, sorted(known), "docs/grids.md")


def _parse_layout(data: dict, name: str) -> Grid:
    _check_keys(data, ("layout", "names", "weights", "edge_rules"))
    layout = data["layout"]
    if not isinstance(layout, dict):
        raise ConfigError("layout", f"expected a mapping, got {describe(layout)}")
    for k in layout:
        if k not in ("rows", "cols", "spacing_mm"):
            raise unknown_key(f"layout.{k}", k, ("rows", "cols", "spacing_mm"), "docs/grids.md")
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
                raise unknown_key(f"{key}.{opt}", opt, (*_LAYOUT_RULE_KEYS, *RULE_KEYS),
                                  "docs/grids.md")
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
                raise unknown_key(f"{key}.{opt}", opt, (*_EDGE_OPTION_KEYS, *RULE_KEYS),
                                  "docs/grids.md")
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
    """The grid as a `nodes:`/`edges:` mapping that `grid_from_data` reads back into the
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
