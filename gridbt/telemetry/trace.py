"""The trace's tree keys: the tree's structure once, then each tick's status changes.

A py_trees tree cannot be rebuilt from a per-tick "active behaviour" alone, so the trace
carries the tree itself. These keys go on the ordinary per-tick records, beside the
older ones (a reader that ignores them still sees one record per tick):

- ``tree`` (first record only): every node, parents before children, as
  ``{"id", "name", "kind", "parent", "index"}``; ``id`` is a small integer stable for
  the run, ``kind`` the behaviour's class (``Sequence``, ``FollowLine``, …), ``parent``
  the parent's id (``null`` for the root) and ``index`` the node's place among its
  parent's children; ``bt`` is what BehaviorTree.CPP would call it (``{"tag", "kind",
  "ports"}``, gridbt.telemetry.groot.model), so a replay can write Groot2's files.
- ``tree_added`` / ``tree_removed``: nodes new since the last record (the Route subtree a
  re-plan installs) and the ids of nodes gone from the tree.
- ``changes``: ``{"id": "STATUS"}`` for every node whose status differs from the last
  record (a new node counts as ``INVALID`` before).

`TreeTrace` writes these keys from a live tree; `TreeState` reads them back and knows,
record by record, the tree and every node's status. `map_info` is the first record's
``map``: the grid, obstacles, start and goal, so a trace can be replayed on its own.
"""

from __future__ import annotations

import bisect
import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import py_trees

from gridbt.telemetry.groot.model import describe

#: The statuses a node can have, as the trace spells them.
STATUSES = ("INVALID", "RUNNING", "SUCCESS", "FAILURE")


def walk(root: py_trees.behaviour.Behaviour) -> Iterator[tuple[py_trees.behaviour.Behaviour,
                                                              py_trees.behaviour.Behaviour | None,
                                                              int]]:
    """Every node as (node, parent, index among the parent's children), parents first."""
    stack: list[tuple[Any, Any, int]] = [(root, None, 0)]
    while stack:
        node, parent, index = stack.pop()
        yield node, parent, index
        children = node.children
        for i in range(len(children) - 1, -1, -1):
            stack.append((children[i], node, i))


class TreeTrace:
    """Turns a live tree into the trace's tree keys, one record at a time.

    The tree is walked every tick (a few dozen nodes): a node is known by its py_trees
    uuid, so a replaced subtree shows up as nodes added and removed, whoever replaced it.
    """

    def __init__(self) -> None:
        self._ids: dict[Any, int] = {}          # py_trees uuid -> trace id
        self._status: dict[int, str] = {}       # trace id -> status in the last record
        self._first = True

    def keys(self, root: py_trees.behaviour.Behaviour) -> dict[str, Any]:
        """The tree keys for this tick's record (only those with something to say)."""
        seen: set[int] = set()
        added: list[dict[str, Any]] = []
        changes: dict[str, str] = {}
        for node, parent, index in walk(root):
            nid = self._ids.get(node.id)
            if nid is None:
                nid = self._ids[node.id] = len(self._ids)
                added.append({"id": nid, "name": node.name, "kind": type(node).__name__,
                              "parent": None if parent is None else self._ids[parent.id],
                              "index": index, "bt": describe(node)})
            seen.add(nid)
            status = node.status.name
            if self._status.get(nid, "INVALID") != status:
                changes[str(nid)] = status
            self._status[nid] = status
        out: dict[str, Any] = {}
        removed = [nid for nid in self._status if nid not in seen]
        for nid in removed:
            del self._status[nid]
        if self._first:
            out["tree"] = added
            self._first = False
        else:
            if added:
                out["tree_added"] = added
            if removed:
                out["tree_removed"] = removed
        if changes:
            out["changes"] = changes
        return out


@dataclass(frozen=True)
class TreeNode:
    """One node of a rebuilt tree."""

    id: int
    name: str
    kind: str
    parent: int | None
    index: int


class TreeState:
    """The tree and its statuses, rebuilt from the tree keys of successive records."""

    def __init__(self) -> None:
        self.nodes: dict[int, TreeNode] = {}
        self.children: dict[int | None, list[int]] = {None: []}
        self.status: dict[int, str] = {}
        #: per node, its BehaviorTree.CPP description (``bt``) when the trace has one
        self.bt: dict[int, dict[str, Any]] = {}
        self.version = 0  # bumps whenever the structure changes
        self._order: tuple[int, list[tuple[TreeNode, int]]] = (-1, [])

    def apply(self, rec: dict[str, Any]) -> bool:
        """Take one record's tree keys in; True when the structure changed.

        A structure no tree has (an id given twice, a parent not yet known, a second root,
        more than `max_nodes` nodes) is a ValueError: a trace read back is untrusted input,
        and a node that is its own ancestor would make `order` walk forever."""
        changed = False
        for nid in rec.get("tree_removed") or []:
            changed |= self._remove(int(nid))
        for raw in (rec.get("tree") or []) + (rec.get("tree_added") or []):
            self._add(TreeNode(int(raw["id"]), str(raw["name"]), str(raw.get("kind", "")),
                               None if raw.get("parent") is None else int(raw["parent"]),
                               int(raw.get("index", 0))))
            if isinstance(raw.get("bt"), dict):
                self.bt[int(raw["id"])] = raw["bt"]
            changed = True
        for key, status in (rec.get("changes") or {}).items():
            nid = int(key)
            if nid in self.nodes:
                self.status[nid] = str(status)
        if changed:
            self.version += 1
        return changed

    #: most nodes a tree may have (gridbt's trees have dozens)
    max_nodes = 20_000

    def _add(self, node: TreeNode) -> None:
        if node.id in self.nodes:
            raise ValueError(f"tree node id {node.id} is given twice")
        if node.parent is None and self.children[None]:
            raise ValueError(f"tree node {node.id} is a second root")
        if node.parent is not None and node.parent not in self.nodes:
            raise ValueError(f"tree node {node.id}: its parent {node.parent} is not in the tree")
        if len(self.nodes) >= self.max_nodes:
            raise ValueError(f"more than {self.max_nodes} tree nodes")
        self.nodes[node.id] = node
        self.status.setdefault(node.id, "INVALID")
        self.children.setdefault(node.id, [])
        siblings = self.children.setdefault(node.parent, [])
        at = bisect.bisect_left(siblings, node.index, key=lambda s: self.nodes[s].index)
        siblings.insert(at, node.id)

    def _remove(self, nid: int) -> bool:
        node = self.nodes.get(nid)
        if node is None:
            return False  # already gone with its parent
        siblings = self.children.get(node.parent, [])
        if nid in siblings:
            siblings.remove(nid)
        self._drop(nid)
        return True

    def _drop(self, nid: int) -> None:
        stack = [nid]  # a loop, not recursion: a chain of thousands of nodes is fine
        while stack:
            n = stack.pop()
            self.nodes.pop(n, None)
            self.status.pop(n, None)
            self.bt.pop(n, None)
            stack.extend(self.children.pop(n, []))

    def order(self) -> list[tuple[TreeNode, int]]:
        """Every node with its depth, parents first, children in order."""
        if self._order[0] == self.version:
            return self._order[1]
        out: list[tuple[TreeNode, int]] = []
        stack = [(nid, 0) for nid in reversed(self.children.get(None, []))]
        while stack:
            nid, depth = stack.pop()
            out.append((self.nodes[nid], depth))
            stack.extend((c, depth + 1) for c in reversed(self.children.get(nid, [])))
        self._order = (self.version, out)
        return out

    def snapshot(self) -> list[dict[str, Any]]:
        """The tree as a JSON list: id, name, kind, parent, depth and status per node."""
        return [{"id": n.id, "name": n.name, "kind": n.kind, "parent": n.parent,
                 "depth": depth, "status": self.status.get(n.id, "INVALID")}
                for n, depth in self.order()]


def map_info(mission: Any, pose: str) -> dict[str, Any]:
    """The first record's ``map``: what a replay draws besides the robot.

    `pose` names what the records' robot position is: ``truth`` (the simulator's ground
    truth) or ``odometry`` (a real robot).
    """
    grid = mission.grid
    pairs: set[tuple[str, str]] = set()
    for e in grid.edges():
        pairs.add((e.src, e.dst) if e.src <= e.dst else (e.dst, e.src))
    return {
        "name": mission.name,
        "grid": grid.name,
        "nodes": {n: [round(float(v), 1) for v in grid.position(n)] for n in grid.names},
        "edges": [list(p) for p in sorted(pairs)],
        "blocked": [list(e) for e in grid.blocked],
        "obstacles": [_jsonable(dataclasses.asdict(o)) for o in mission.obstacles],
        "start": {"node": mission.start.node, "heading_deg": mission.start_heading},
        "goal": {"node": mission.goal.node,
                 "heading_deg": None if mission.goal.heading is None
                 else float(mission.goal.heading)},
        "tick_hz": float(mission.executive.tick_hz),
        "robot_radius_mm": float(mission.sim.body.radius_mm),
        "pose": pose,
    }


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value
