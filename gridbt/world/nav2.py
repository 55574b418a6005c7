"""Nav2 route graphs (GeoJSON) to gridbt grids and back: `gridbt grid import` / `export`.

Nav2's route server reads a GeoJSON FeatureCollection: nodes are Point features with an
integer `id` (coordinates in metres), edges are LineString / MultiLineString features
with `id`, `startid` and `endid` (one feature per direction); ids are unique over nodes
and edges together. What gridbt takes from it:

- positions: metres × 1000 = gridbt's mm; the node's name is `metadata.name`, else `n{id}`;
- an edge's `cost` > 0 is its weight; 0 or no cost means its length in metres (Nav2's
  distance scorer);
- edge metadata `speed_limit` (Nav2's percentage of the maximum speed, here of
  `control.speed_mm_s`), `abs_speed_limit` (m/s), `penalty`, `class`, and gridbt's own
  `closed` and `length_mm`;
- node operations triggered on reaching the node (`trigger: NODE`): `stop` with
  `wait_for` (s) becomes a `wait` action; `snapshot`, `signal` and `module:Class` types
  become those actions with the operation's metadata as their args.

Everything else (other metadata, edge operations, `overridable`, frames other than
`map`) is left out and listed in the report; export writes everything gridbt has, so
export then import gives the same grid back.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from gridbt.config.schema import describe
from gridbt.config.yamlfile import parse_text, read_text
from gridbt.errors import ConfigError
from gridbt.world.edgerules import parse_rule
from gridbt.world.grid import Grid
from gridbt.world.gridfile import grid_data, grid_from_data

#: The coordinate reference Nav2's own graph saver writes (gridbt's metres are local).
CRS = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::3857"}}
#: Geometry types Nav2 reads as nodes and as edges.
NODE_GEOMETRY = ("Point",)
EDGE_GEOMETRY = ("LineString", "MultiLineString")
#: Node operation types that are gridbt actions of the same name (their metadata = args).
SAME_NAME_ACTIONS = ("wait", "snapshot", "signal")


class Report:
    """What was left out, grouped: `what` -> the places it was found."""

    def __init__(self) -> None:
        self._items: dict[str, list[str]] = {}

    def add(self, what: str, where: str) -> None:
        self._items.setdefault(what, []).append(where)

    def lines(self) -> list[str]:
        out = []
        for what, where in self._items.items():
            shown = ", ".join(where[:5]) + (f" … ({len(where)} in all)" if len(where) > 5 else "")
            out.append(f"{what}: {shown}")
        return out


# ----- reading ------------------------------------------------------------------------------
#: Longest number read, characters (a float's repr has at most 24).
MAX_NUMBER_CHARS = 40
#: Largest coordinate or cost, metres (a floor, or a city in EPSG:3857, fits).
MAX_METRES = 1e9
#: Longest node name, characters.
MAX_NAME_CHARS = 100


class _Huge(str):
    """A number too long to convert (5,000 digits): kept as its text so that the error can
    name the feature it is in."""


def _bounded(text: str, make: type) -> Any:
    return _Huge(text) if len(text) > MAX_NUMBER_CHARS else make(text)


def _huge_in(value: Any) -> _Huge | None:
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, _Huge):
            return v
        if isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)
    return None


def read_geojson(path: str | Path) -> Any:
    """The parsed JSON of a file; unreadable files (not a regular file, larger than the
    loader's limit) and syntax errors are one-line errors. Numbers longer than
    `MAX_NUMBER_CHARS` are not converted (the import refuses them, naming the feature)."""
    p = Path(path)
    return parse_geojson(read_text(p, "a GeoJSON file"), str(p))


def parse_geojson(text: str, source: str) -> Any:
    """`read_geojson` on text already read (`source` names it in messages)."""
    p = source
    try:
        return json.loads(text, parse_int=lambda t: _bounded(t, int),
                          parse_float=lambda t: _bounded(t, float))
    except json.JSONDecodeError as exc:
        raise ConfigError("", f"not JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}",
                          str(p)) from None
    except RecursionError:
        raise ConfigError("", "not a GeoJSON file: nested too deeply", str(p)) from None


def _id(value: Any, key: str, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        if isinstance(value, float) and value.is_integer() and value >= 0:
            return int(value)
        raise ConfigError(key, f"{what} must be a whole number ≥ 0, got {describe(value)}")
    return value


def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(key, f"expected a number, got {describe(value)}")
    if abs(value) > MAX_METRES:
        raise ConfigError(key, f"{float(value):g} is beyond {MAX_METRES:g} (metres)")
    return float(value)


def _mapping(value: Any, key: str, what: str) -> dict:
    if not isinstance(value, dict):
        raise ConfigError(key, f"{what} must be an object, got {describe(value)}")
    return value


def _operations(props: Mapping[str, Any], key: str) -> list[tuple[str, dict]]:
    """(name, operation) pairs of a feature's `operations` (an object or a list)."""
    ops = props.get("operations")
    if ops is None:
        return []
    if isinstance(ops, dict):
        pairs = list(ops.items())
    elif isinstance(ops, list):
        pairs = [(str(i), op) for i, op in enumerate(ops)]
    else:
        raise ConfigError(f"{key}.operations", f"must be an object or a list, got "
                          f"{describe(ops)}")
    out = []
    for name, op in pairs:
        sub = f"{key}.operations.{name}"
        op = _mapping(op, sub, "an operation")
        if not isinstance(op.get("type"), str) or not op["type"]:
            raise ConfigError(f"{sub}.type", f"expected the operation's type, got "
                              f"{describe(op.get('type'))}")
        out.append((str(name), op))
    return out


def _node_action(op: dict, name: str, where: str, report: Report) -> dict[str, Any] | None:
    """The gridbt action for node operation `name`, or None (reported, saying where it was
    looked for) when there is none."""
    kind, trigger = op["type"], op.get("trigger", "NODE")
    meta = op.get("metadata") or {}
    if trigger != "NODE":
        report.add(f"node operation {kind!r} with trigger {trigger} (gridbt runs actions on "
                   "reaching a node)", where)
        return None
    if not isinstance(meta, dict):
        report.add(f"node operation {kind!r} whose metadata is not an object", where)
        return None
    if kind == "stop":
        wait = meta.get("wait_for")
        if isinstance(wait, int | float) and not isinstance(wait, bool) and wait >= 0:
            rest = sorted(set(meta) - {"wait_for"})
            if rest:
                report.add(f"stop metadata {', '.join(rest)}", where)
            return {"use": "wait", "args": {"seconds": float(wait)}}
        got = (f"is {describe(wait)}" if "wait_for" in meta else "is missing"
               + (" (a wait_for beside metadata is not read)" if "wait_for" in op else ""))
        report.add(f"stop operation without a wait: operations.{name}.metadata.wait_for "
                   f"(seconds, 0 or more) {got}", where)
        return None
    if kind in SAME_NAME_ACTIONS or ":" in kind:
        return {"use": kind, "args": dict(meta)}
    report.add(f"node operation {kind!r} (no gridbt action of that type)", where)
    return None


def import_graph(obj: Any, name: str) -> tuple[dict[str, Any], list[str]]:
    """A Nav2 route graph (parsed GeoJSON) as grid-file data, and what was left out.

    Malformed input is a ConfigError naming the feature (`features[3]`)."""
    obj = _mapping(obj, "", "a route graph")
    if obj.get("type") != "FeatureCollection":
        raise ConfigError("type", f"not a GeoJSON FeatureCollection (type "
                          f"{describe(obj.get('type'))})")
    features = obj.get("features")
    if not isinstance(features, list):
        raise ConfigError("features", f"expected a list of features, got {describe(features)}")
    report = Report()
    for k in obj:
        if k not in ("type", "features", "name", "crs"):
            report.add(f"top-level key {k!r}", "the collection")
    ids: dict[int, str] = {}
    nodes: dict[int, tuple[str, float, float, list[dict[str, Any]]]] = {}
    edges: list[tuple[str, int, dict]] = []
    for i, f in enumerate(features):
        key = f"features[{i}]"
        f = _mapping(f, key, "a feature")
        huge = _huge_in(f)
        if huge is not None:
            raise ConfigError(key, f"a number of {len(huge)} characters (at most "
                              f"{MAX_NUMBER_CHARS})")
        geometry = _mapping(f.get("geometry"), f"{key}.geometry", "the geometry")
        props = _mapping(f.get("properties"), f"{key}.properties", "the properties")
        kind = geometry.get("type")
        if kind not in NODE_GEOMETRY + EDGE_GEOMETRY:
            report.add(f"{kind} feature (neither a node nor an edge)", key)
            continue
        what = "node" if kind in NODE_GEOMETRY else "edge"
        if "id" not in props:
            raise ConfigError(f"{key}.properties.id",
                              f"{'a node' if what == 'node' else 'an edge'} needs an id")
        fid = _id(props["id"], f"{key}.properties.id", "an id")
        if fid in ids:
            raise ConfigError(f"{key}.properties.id", f"duplicate id {fid} (also {ids[fid]}; "
                              "ids are unique over nodes and edges)")
        ids[fid] = key
        if what == "node":
            nodes[fid] = _read_node(geometry, props, key, fid, report)
        else:
            edges.append((key, fid, props))
    if not nodes:
        raise ConfigError("features", "no nodes (Point features)")
    named: dict[str, int] = {}  # name -> node id (one pass: 9,500 nodes are quick)
    for fid, (n, *_) in nodes.items():
        if n in named:
            raise ConfigError(ids[fid], f"node {fid} is named {n!r} like node {named[n]}")
        named[n] = fid
    data_nodes = {n: [round(x * 1000.0, 6), round(y * 1000.0, 6)] for n, x, y, _ in
                  nodes.values()}
    at_nodes = {n: acts for n, _, _, acts in nodes.values() if acts}
    rows = [_read_edge(props, key, fid, nodes, report) for key, fid, props in edges]
    seen: dict[tuple[str, str], str] = {}
    for (key, _, _), row in zip(edges, rows, strict=True):
        pair = (row[0], row[1])
        if pair in seen:
            raise ConfigError(key, f"duplicate edge {pair[0]}→{pair[1]} (also {seen[pair]})")
        seen[pair] = key
    data: dict[str, Any] = {"name": name, "nodes": data_nodes, "edges": rows}
    if at_nodes:
        data["at_nodes"] = at_nodes
    return data, report.lines()


def _read_node(geometry: dict, props: dict, key: str, fid: int,
               report: Report) -> tuple[str, float, float, list[dict[str, Any]]]:
    xy = geometry.get("coordinates")
    if not (isinstance(xy, list) and len(xy) in (2, 3)):
        raise ConfigError(f"{key}.geometry.coordinates", f"node {fid}: expected [x, y] in "
                          f"metres, got {describe(xy)}")
    x, y = (_number(v, f"{key}.geometry.coordinates") for v in xy[:2])
    where = f"node {fid}"
    if len(xy) == 3 and xy[2] != 0:
        report.add("height (z) of nodes", where)
    meta = props.get("metadata") or {}
    if not isinstance(meta, dict):
        raise ConfigError(f"{key}.properties.metadata", f"must be an object, got "
                          f"{describe(meta)}")
    name = meta.get("name", f"n{fid}")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{key}.properties.metadata.name", f"expected text, got "
                          f"{describe(name)}")
    if not name.isprintable() or name != name.strip() or len(name) > MAX_NAME_CHARS:
        raise ConfigError(f"{key}.properties.metadata.name", f"node {fid}: a node name is "
                          f"one line of at most {MAX_NAME_CHARS} printable characters, no "
                          f"space at either end (got {describe(name)})")
    for k in meta:
        if k != "name":
            report.add(f"node metadata {k!r}", where)
    for k in props:
        if k not in ("id", "metadata", "operations", "frame"):
            report.add(f"node property {k!r}", where)
    if props.get("frame", "map") != "map":
        report.add(f"frame {props['frame']!r} (gridbt grids have one frame)", where)
    actions = []
    for op_name, op in _operations(props, f"{key}.properties"):
        action = _node_action(op, op_name, where, report)
        if action is not None:
            actions.append(action)
    return name, x, y, actions


def _read_edge(props: dict, key: str, fid: int, nodes: Mapping[int, tuple],
               report: Report) -> list[Any]:
    ends = []
    for end in ("startid", "endid"):
        if end not in props:
            raise ConfigError(f"{key}.properties.{end}", f"edge {fid} needs a {end}")
        nid = _id(props[end], f"{key}.properties.{end}", end)
        if nid not in nodes:
            raise ConfigError(f"{key}.properties.{end}", f"edge {fid}: {end} {nid} is not "
                              "the id of a node")
        ends.append(nid)
    if ends[0] == ends[1]:
        raise ConfigError(key, f"edge {fid} runs from node {ends[0]} to itself")
    (a, xa, ya, _), (b, xb, yb, _) = nodes[ends[0]], nodes[ends[1]]
    where = f"edge {fid}"
    cost = props.get("cost", 0.0)
    cost = 0.0 if cost is None else _number(cost, f"{key}.properties.cost")
    if cost < 0:
        raise ConfigError(f"{key}.properties.cost", f"edge {fid}: cost must be ≥ 0, got "
                          f"{cost:g}")
    meta = props.get("metadata") or {}
    if not isinstance(meta, dict):
        raise ConfigError(f"{key}.properties.metadata", f"must be an object, got "
                          f"{describe(meta)}")
    opts: dict[str, Any] = {}
    mkey = f"{key}.properties.metadata"
    if "speed_limit" in meta:
        pct = _number(meta["speed_limit"], f"{mkey}.speed_limit")
        if not 0 < pct <= 100:
            raise ConfigError(f"{mkey}.speed_limit", f"edge {fid}: a percentage of the "
                              f"maximum speed, more than 0 and at most 100 (got {pct:g})")
        if pct <= 1:
            report.add("speed_limit ≤ 1 read as a percentage (Nav2's AdjustSpeedLimit "
                       "reads percent, its DistanceScorer a fraction)", where)
        opts["speed_limit_pct"] = pct
    if "abs_speed_limit" in meta:
        v = _number(meta["abs_speed_limit"], f"{mkey}.abs_speed_limit")
        if v <= 0:
            raise ConfigError(f"{mkey}.abs_speed_limit", f"edge {fid}: m/s, must be greater "
                              f"than 0 (got {v:g})")
        opts["speed_limit_mm_s"] = round(v * 1000.0, 6)
    for k in ("penalty", "class", "closed", "length_mm"):
        if k in meta:
            opts[k] = meta[k]
    try:
        parse_rule({k: v for k, v in opts.items() if k != "length_mm"}, mkey)
    except ConfigError as exc:
        raise ConfigError(exc.key, f"edge {fid}: {exc.message}") from None
    for k in meta:
        if k not in ("speed_limit", "abs_speed_limit", "penalty", "class", "closed",
                     "length_mm"):
            report.add(f"edge metadata {k!r}", where)
    for k in props:
        if k not in ("id", "startid", "endid", "cost", "metadata", "operations"):
            report.add(f"edge property {k!r}", where)
    for _, op in _operations(props, f"{key}.properties"):
        report.add(f"edge operation {op['type']!r} (gridbt has no actions on edges)", where)
    length_m = math.hypot(xb - xa, yb - ya)
    if length_m <= 0 and "length_mm" not in opts:
        raise ConfigError(key, f"edge {fid}: nodes {ends[0]} and {ends[1]} are at the same "
                          "place (a grid's edges have a length; give metadata.length_mm)")
    weight = cost if cost > 0 else length_m
    if weight <= 0:
        raise ConfigError(key, f"edge {fid}: no cost and its nodes are at the same place")
    return [a, b, weight, opts] if opts else [a, b, weight]


# ----- writing ------------------------------------------------------------------------------
def _op_type(use: str) -> str:
    return "stop" if use == "wait" else use


def grid_yaml(data: Mapping[str, Any], header: list[str]) -> str:
    """Grid-file data as YAML, one node and one edge a line, `header` as comments on top."""
    import yaml

    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)  # libyaml's: 9,500 nodes in 0.2 s

    def flow(value: Any) -> str:
        # in a list, so that a plain scalar comes without YAML's document end marker
        text = yaml.dump([value], Dumper=dumper, default_flow_style=True, sort_keys=False,
                         allow_unicode=True, width=10**6).strip()
        result: str = text[1:-1]
        return result

    lines = [f"# {h}" for h in header]
    lines.append(f"name: {flow(data['name'])}")
    lines.append("nodes:                       # name: [x_mm, y_mm]")
    lines += [f"  {flow(n)}: {flow(xy)}" for n, xy in data["nodes"].items()]
    lines.append("edges:                       # [from, to, weight, {options}]")
    lines += [f"  - {flow(row)}" for row in data["edges"]]
    if data.get("at_nodes"):
        lines.append("at_nodes:")
        for n, acts in data["at_nodes"].items():
            lines.append(f"  {flow(n)}: {flow(acts)}")
    return "\n".join(lines) + "\n"


def loadable_yaml(data: Mapping[str, Any], header: list[str], source: str) -> str:
    """`grid_yaml`, read back by the loader before it is written: the importer never
    writes a grid file gridbt would then refuse (a ConfigError on `source` says why)."""
    text = grid_yaml(data, header)
    try:
        back = grid_from_data(parse_text(text, source))
    except ConfigError as exc:
        raise ConfigError("", f"the grid file would not load again, so it is not written: "
                          f"{exc.key + ': ' if exc.key else ''}{exc.message}", source) from None
    if back.names != list(data["nodes"]):
        raise ConfigError("", "the grid file would not load the same node names, so it is "
                          "not written", source)
    return text


def export_graph(grid: Grid) -> tuple[dict[str, Any], list[str]]:
    """The grid as a Nav2 route graph (GeoJSON, metres), and what could not be written."""
    report = Report()
    names = list(grid.names)
    features: list[dict[str, Any]] = []
    for i, (name, (x, y)) in enumerate(zip(names, grid.xy.tolist(), strict=True)):
        props: dict[str, Any] = {"id": i, "frame": "map", "metadata": {"name": name}}
        ops: dict[str, Any] = {}
        for action in grid.node_actions.get(name, []):
            use, args = action.get("use"), dict(action.get("args") or {})
            if "name" in action:
                report.add("names of node actions", name)
            meta = ({"wait_for": float(args.pop("seconds", 1.0)), **args} if use == "wait"
                    else args)
            kind = _op_type(str(use))
            label = kind if kind not in ops else f"{kind}_{len(ops) + 1}"
            ops[label] = {"type": kind, "trigger": "NODE", "metadata": meta}
        if ops:
            props["operations"] = ops
        features.append({"type": "Feature", "geometry": {
            "type": "Point", "coordinates": [x / 1000.0, y / 1000.0]}, "properties": props})
    n = len(names)
    data = grid_data(grid)
    for k, row in enumerate(_directed(data["edges"])):
        a, b, w, opts = row
        emeta: dict[str, Any] = {}
        if "speed_limit_pct" in opts:
            emeta["speed_limit"] = opts["speed_limit_pct"]
        if "speed_limit_mm_s" in opts:
            emeta["abs_speed_limit"] = opts["speed_limit_mm_s"] / 1000.0
        for key in ("penalty", "class", "closed", "length_mm"):
            if key in opts:
                emeta[key] = opts[key]
        s, d = grid.index[a], grid.index[b]
        props = {"id": n + k, "startid": s, "endid": d, "cost": w}
        if emeta:
            props["metadata"] = emeta
        (xa, ya), (xb, yb) = grid.xy[s].tolist(), grid.xy[d].tolist()
        features.append({"type": "Feature", "geometry": {
            "type": "MultiLineString",
            "coordinates": [[[xa / 1000.0, ya / 1000.0], [xb / 1000.0, yb / 1000.0]]]},
            "properties": props})
    return ({"type": "FeatureCollection", "name": grid.name, "crs": CRS,
             "features": features}, report.lines())


def _directed(rows: list[list[Any]]) -> list[tuple[str, str, float, dict[str, Any]]]:
    """Grid-file edge rows as one (from, to, weight, options) per direction."""
    out = []
    for row in rows:
        a, b, w = row[:3]
        opts = dict(row[3]) if len(row) > 3 else {}
        both = opts.pop("both", False)
        out.append((a, b, w, opts))
        if both:
            out.append((b, a, w, dict(opts)))
    return out
