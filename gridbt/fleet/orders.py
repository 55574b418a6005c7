"""VDA 5050 orders against the grid (§6.6 of the standard): checking an order message,
and the order the vehicle holds (its released base, its horizon, stitching updates).

Node ids are the grid's node names and node positions the grid's (metres, the map frame).
A refused order is an `OrderRefusal` carrying the standard's error type and references.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from gridbt.world.grid import Grid

#: a given nodePosition may be this far from the grid's node, m
POSITION_TOLERANCE_M = 0.1
#: the blocking types of 3.0 and of 2.x (no SINGLE)
BLOCKING_TYPES = ("NONE", "SINGLE", "SOFT", "HARD")
BLOCKING_TYPES_2 = ("NONE", "SOFT", "HARD")


class OrderRefusal(Exception):
    """An order or update that is not taken: `error_type` is the standard's
    (validationError, noRouteError, orderError, orderUpdateError)."""

    def __init__(self, error_type: str, description: str,
                 references: list[tuple[str, str]] | None = None,
                 v3_type: str | None = None) -> None:
        super().__init__(description)
        self.error_type = error_type
        self.v3_type = v3_type          # the 3.0 name when it is not 2.x's in 3.0 spelling
        self.description = description
        self.references = list(references or [])


@dataclass
class OrderAction:
    """One action of a node or an edge, as the master sent it."""

    action_id: str
    action_type: str
    blocking_type: str
    params: dict[str, Any]
    description: str | None = None


@dataclass
class OrderNode:
    node_id: str
    sequence_id: int
    released: bool
    actions: list[OrderAction] = field(default_factory=list)


@dataclass
class OrderEdge:
    edge_id: str
    sequence_id: int
    released: bool
    start: str
    end: str
    max_speed_m_s: float | None = None
    actions: list[OrderAction] = field(default_factory=list)


@dataclass
class CheckedOrder:
    """An order message that passed every check, nodes and edges in sequence order."""

    order_id: str
    update_id: int
    nodes: list[OrderNode]
    edges: list[OrderEdge]


def _need(msg: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str) -> Any:
    value = msg.get(key)
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is int):
        raise OrderRefusal("validationError", f"{where}{key}: missing or of the wrong type",
                           [(key, str(value)[:40])])
    return value


def _element(raw: Any, where: str, id_key: str) -> tuple[str, str, int, bool]:
    """A node or an edge of the order: (where in the message, its id, sequenceId, released)."""
    if not isinstance(raw, dict):
        raise OrderRefusal("validationError", f"{where}: expected an object")
    here = where + "."
    return (here, _need(raw, id_key, str, here), _need(raw, "sequenceId", int, here),
            _need(raw, "released", bool, here))


def _actions(raw: Any, where: str, known: set[str],
             blocking_types: tuple[str, ...]) -> list[OrderAction]:
    if raw is None:
        return []
    if not isinstance(raw, list):
        raise OrderRefusal("validationError", f"{where}actions: expected an array")
    out = []
    for i, a in enumerate(raw):
        here = f"{where}actions[{i}]."
        if not isinstance(a, dict):
            raise OrderRefusal("validationError", f"{here[:-1]}: expected an object")
        aid = _need(a, "actionId", str, here)
        atype = _need(a, "actionType", str, here)
        blocking = a.get("blockingType", "HARD")
        if blocking not in blocking_types:
            raise OrderRefusal("validationError", f"{here}blockingType {blocking!r} is not "
                               f"one of {', '.join(blocking_types)}", [("actionId", aid)])
        if atype not in known:
            raise OrderRefusal("validationError", f"{here}actionType {atype!r} is not an action "
                               f"of this vehicle (it has: {', '.join(sorted(known))})",
                               [("actionId", aid), ("actionType", atype)])
        params: dict[str, Any] = {}
        for p in a.get("actionParameters") or []:
            if not isinstance(p, dict) or not isinstance(p.get("key"), str):
                raise OrderRefusal("validationError", f"{here}actionParameters: each needs a "
                                   "key and a value", [("actionId", aid)])
            params[p["key"]] = p.get("value")
        out.append(OrderAction(aid, atype, blocking, params, a.get("actionDescription")))
    return out


def check_order(msg: dict[str, Any], grid: Grid, map_id: str, action_types: set[str],
                blocking_types: tuple[str, ...] = BLOCKING_TYPES) -> CheckedOrder:
    """Check an order message against the grid: types, sequence ids, node ids and positions,
    that each edge joins its neighbours and exists in the grid (closed and one-way edges
    honoured), the base a prefix, every action known with a blocking type of the protocol
    version spoken. Raises OrderRefusal."""
    order_id = _need(msg, "orderId", str, "")
    update_id = _need(msg, "orderUpdateId", int, "")
    raw_nodes = _need(msg, "nodes", list, "")
    raw_edges = _need(msg, "edges", list, "")
    if not raw_nodes:
        raise OrderRefusal("validationError", "nodes: an order needs at least one node",
                           [("orderId", order_id)])
    if len(raw_edges) != len(raw_nodes) - 1:
        raise OrderRefusal("validationError", f"{len(raw_nodes)} nodes need "
                           f"{len(raw_nodes) - 1} edges, got {len(raw_edges)}",
                           [("orderId", order_id)])
    nodes: list[OrderNode] = []
    for i, n in enumerate(raw_nodes):
        where, nid, seq, released = _element(n, f"nodes[{i}]", "nodeId")
        if nid not in grid:
            raise OrderRefusal("validationError", f"node {nid!r} is not a node of the map "
                               f"{map_id} (nodes: {grid.describe_nodes()})", [("nodeId", nid)])
        pos = n.get("nodePosition")
        if pos is not None:
            _check_position(pos, nid, grid, map_id)
        nodes.append(OrderNode(nid, seq, released, _actions(n.get("actions"), where,
                                                            action_types, blocking_types)))
    edges: list[OrderEdge] = []
    for i, e in enumerate(raw_edges):
        where, eid, seq, released = _element(e, f"edges[{i}]", "edgeId")
        a = _need(e, "startNodeId", str, where)
        b = _need(e, "endNodeId", str, where)
        speed = e.get("maxSpeed", e.get("maximumSpeed"))   # 2.x, 3.0
        if speed is not None and (not isinstance(speed, int | float) or isinstance(speed, bool)
                                  or speed <= 0):
            raise OrderRefusal("validationError", f"{where}maxSpeed must be a positive number",
                               [("edgeId", eid)])
        edges.append(OrderEdge(eid, seq, released, a, b,
                               None if speed is None else float(speed),
                               _actions(e.get("actions"), where, action_types,
                                        blocking_types)))
    _check_sequence(nodes, edges, order_id)
    closed = set(grid.closed)
    for edge in edges:
        if grid.edge(edge.start, edge.end) is None or (edge.start, edge.end) in closed:
            why = "is closed" if grid.edge(edge.start, edge.end) else "does not exist"
            raise OrderRefusal("noRouteError", f"edge {edge.edge_id}: the grid's edge "
                               f"{edge.start}→{edge.end} {why}",
                               [("edgeId", edge.edge_id), ("orderId", order_id)])
    return CheckedOrder(order_id, update_id, nodes, edges)


def _check_position(pos: Any, nid: str, grid: Grid, map_id: str) -> None:
    if not isinstance(pos, dict) or not all(isinstance(pos.get(k), int | float)
                                            for k in ("x", "y")):
        raise OrderRefusal("validationError", f"node {nid}: nodePosition needs x and y",
                           [("nodeId", nid)])
    if pos.get("mapId") != map_id:
        raise OrderRefusal("validationError", f"node {nid}: mapId {pos.get('mapId')!r} is not "
                           f"this vehicle's map {map_id!r}", [("nodeId", nid)])
    gx, gy = grid.position(nid)
    d = math.hypot(float(pos["x"]) - gx / 1000.0, float(pos["y"]) - gy / 1000.0)
    if d > POSITION_TOLERANCE_M:
        raise OrderRefusal("validationError", f"node {nid}: nodePosition is {d:.2f} m from the "
                           f"grid's node ({gx / 1000:g}, {gy / 1000:g})", [("nodeId", nid)])


def _check_sequence(nodes: list[OrderNode], edges: list[OrderEdge], order_id: str) -> None:
    """Nodes and edges alternate by sequenceId (node, edge, node, ...), each edge joins the
    nodes beside it, and the released ones come first (the base, then the horizon)."""
    for i, edge in enumerate(edges):
        a, b = nodes[i], nodes[i + 1]
        if not a.sequence_id < edge.sequence_id < b.sequence_id:
            raise OrderRefusal("validationError", f"edge {edge.edge_id}: sequenceId "
                               f"{edge.sequence_id} is not between its nodes' "
                               f"({a.sequence_id}, {b.sequence_id})", [("edgeId", edge.edge_id)])
        if (edge.start, edge.end) != (a.node_id, b.node_id):
            raise OrderRefusal("validationError", f"edge {edge.edge_id} joins {edge.start}→"
                               f"{edge.end}, not the nodes beside it {a.node_id}→{b.node_id}",
                               [("edgeId", edge.edge_id)])
    if not nodes[0].released:
        raise OrderRefusal("validationError", "the first node must be released (the base)",
                           [("orderId", order_id)])
    flags = [n.released for n in nodes]
    base = flags.index(False) if False in flags else len(flags)
    if any(flags[base:]) or any(e.released for e in edges[base:]) \
            or not all(e.released for e in edges[:base - 1]):
        raise OrderRefusal("validationError", "released nodes and edges must come first "
                           "(the base), then the horizon", [("orderId", order_id)])


@dataclass
class HeldOrder:
    """The order the vehicle holds: what is left of it (nodes and edges not yet passed,
    base and horizon) and the last node passed."""

    order_id: str
    update_id: int
    nodes: list[OrderNode]          # not yet reached (the first: where the robot stands)
    edges: list[OrderEdge]

    @property
    def base_end(self) -> OrderNode | None:
        """The last released node (the decision point)."""
        released = [n for n in self.nodes if n.released]
        return released[-1] if released else None

    def stitch(self, update: CheckedOrder) -> None:
        """Take an update of this order (§6.6.2): its first node must be the last base node
        (same nodeId and sequenceId); the horizon is replaced by the update's nodes."""
        end = self.base_end
        first = update.nodes[0]
        if end is None or (first.node_id, first.sequence_id) != (end.node_id, end.sequence_id):
            have = f"{end.node_id} (sequenceId {end.sequence_id})" if end else "none"
            raise OrderRefusal("orderUpdateError", f"the update starts at {first.node_id} "
                               f"(sequenceId {first.sequence_id}), not at the end of the base: "
                               f"{have}", [("orderId", update.order_id),
                                           ("orderUpdateId", str(update.update_id))])
        keep = self.nodes.index(end)
        end.actions = end.actions + first.actions
        self.nodes = self.nodes[:keep + 1] + update.nodes[1:]
        self.edges = self.edges[:keep] + update.edges
        self.update_id = update.update_id
