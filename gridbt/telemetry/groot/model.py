"""A py_trees tree seen as a BehaviorTree.CPP v4 tree: tags, kinds, ports and `_uid`s.

BT.CPP numbers a tree's nodes as it creates them from the XML, parents before children
(pre-order), from 1 (`XMLParser::PImpl::createNodeFromXML`, `Tree::getUID`); Groot2 knows
a node only by that number. Here the same numbering is made from gridbt's tree.

What a node becomes (`describe`), by its BT.CPP meaning, not its py_trees class name:

- `Sequence(memory=True)` → `Sequence` (a RUNNING child is resumed, a failure restarts);
  `memory=False` → `ReactiveSequence` (every child again each tick);
- `Selector(memory=True)` → `Fallback`, `memory=False` → `ReactiveFallback`;
- `Parallel` → `Parallel` with `success_count` (-1: all, 1: one) and `failure_count` 1;
- py_trees decorators with a BT.CPP twin (`Inverter`, `FailureIsSuccess` → `ForceSuccess`,
  `SuccessIsFailure` → `ForceFailure`); any other decorator keeps its class name;
- gridbt's composites that tick like a py_trees one (the Route is a memory Sequence) get
  that one's tag; `NodeActions` (finished actions stay finished across a pause) is
  BT.CPP's `SequenceWithMemory`;
- every leaf is a custom ID, its class name (`FollowLine`, `Paused`, …), an `Action`, or a
  `Condition` when it only asks a question (gridbt's `Condition` classes); its simple
  public parameters (numbers, words, flags, tuples of them) are its ports.

The same description goes into the trace's tree keys (``bt``), so a replay rebuilds the
tree BT.CPP would see without the mission's code.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import py_trees

#: BT.CPP 4's built-in node IDs: a gridbt class of one of these names would collide.
BUILTIN_IDS = frozenset({
    "AlwaysFailure", "AlwaysSuccess", "AsyncFallback", "AsyncSequence", "Delay", "Fallback",
    "ForceFailure", "ForceSuccess", "IfThenElse", "Inverter", "KeepRunningUntilFailure",
    "LoopBool", "LoopDouble", "LoopInt", "LoopString", "Parallel", "ParallelAll",
    "Precondition", "ReactiveFallback", "ReactiveSequence", "Repeat",
    "RetryUntilSuccessful", "RunOnce", "Script", "ScriptCondition", "Sequence",
    "SequenceWithMemory", "SetBlackboard", "SkipUnlessUpdated", "Sleep", "SubTree",
    "Switch2", "Switch3", "Switch4", "Switch5", "Switch6", "Timeout", "UnsetBlackboard",
    "WaitValueUpdate", "WasEntryUpdated", "WhileDoElse",
})

#: gridbt composites whose tick differs from their py_trees base, by BT.CPP meaning.
CUSTOM_COMPOSITES = {"NodeActions": "SequenceWithMemory"}

#: py_trees decorators with a BT.CPP twin.
DECORATORS = {"Inverter": "Inverter", "FailureIsSuccess": "ForceSuccess",
              "SuccessIsFailure": "ForceFailure"}

#: Attributes every py_trees behaviour has (never ports).
_NOT_PORTS = frozenset({"id", "name", "qualified_name", "feedback_message", "memory",
                        "index", "k", "status", "blackbox_level"})

#: py_trees status name -> BT.CPP NodeStatus value (IDLE 0, RUNNING 1, SUCCESS 2, FAILURE 3).
STATUS_CODE = {"INVALID": 0, "RUNNING": 1, "SUCCESS": 2, "FAILURE": 3}
CODE_NAME = {0: "IDLE", 1: "RUNNING", 2: "SUCCESS", 3: "FAILURE", 4: "SKIPPED"}


def describe(node: py_trees.behaviour.Behaviour) -> dict[str, Any]:
    """{"tag", "kind", "ports"} of one behaviour (module doc); kind is BT.CPP's node type
    (`Control`, `Decorator`, `Action`, `Condition`), `ports` are strings by name."""
    cls = type(node).__name__
    ports: dict[str, str] = {}
    if isinstance(node, py_trees.composites.Composite):
        tag = CUSTOM_COMPOSITES.get(cls) or _composite_tag(node, ports)
        return {"tag": tag, "kind": "Control", "ports": ports}
    if isinstance(node, py_trees.decorators.Decorator):
        return {"tag": DECORATORS.get(cls) or _custom(cls), "kind": "Decorator",
                "ports": _ports(node) if cls not in DECORATORS else {}}
    condition = any(c.__name__ == "Condition" for c in type(node).__mro__)
    return {"tag": _custom(cls), "kind": "Condition" if condition else "Action",
            "ports": _ports(node)}


def _composite_tag(node: py_trees.behaviour.Behaviour, ports: dict[str, str]) -> str:
    memory = bool(getattr(node, "memory", False))
    if isinstance(node, py_trees.composites.Sequence):
        return "Sequence" if memory else "ReactiveSequence"
    if isinstance(node, py_trees.composites.Selector):
        return "Fallback" if memory else "ReactiveFallback"
    if isinstance(node, py_trees.composites.Parallel):
        one = isinstance(node.policy, py_trees.common.ParallelPolicy.SuccessOnOne)
        ports["success_count"] = "1" if one else "-1"
        ports["failure_count"] = "1"
        return "Parallel"
    return _custom(type(node).__name__)


def _custom(cls: str) -> str:
    """A custom ID: the class name, unless BT.CPP has a built-in of that name."""
    return f"Gridbt{cls}" if cls in BUILTIN_IDS else cls


def _ports(node: py_trees.behaviour.Behaviour) -> dict[str, str]:
    """The behaviour's simple public parameters as port strings (BT.CPP writes a port's
    value as text; a tuple as its items joined by `;`, as BT.CPP's vector ports do)."""
    out: dict[str, str] = {}
    for key, value in sorted(vars(node).items()):
        if key.startswith("_") or key in _NOT_PORTS or not key[0].isalpha():
            continue
        text = _port_text(value)
        if text is not None:
            out[key] = text
    return out


def _port_text(value: Any) -> str | None:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, str)):
        return str(value)
    if isinstance(value, tuple) and value and all(
            isinstance(v, (int, float, str)) and not isinstance(v, bool) for v in value):
        return ";".join(str(v) for v in value)
    return None


@dataclass
class BtNode:
    """One node of the BT.CPP view: `_uid`, tag, kind, instance name, ports, children;
    `key` is what the caller knows the node by (a trace id, a py_trees uuid)."""

    uid: int
    tag: str
    kind: str
    name: str
    ports: dict[str, str]
    key: Any = None
    children: list[BtNode] = field(default_factory=list)


@dataclass
class BtTree:
    """A tree numbered as BT.CPP numbers it: `nodes[uid - 1]` is the node of that uid."""

    root: BtNode
    nodes: list[BtNode]
    tree_id: str = "MainTree"

    def by_key(self) -> dict[Any, BtNode]:
        return {n.key: n for n in self.nodes}


def number(root: BtNode, tree_id: str = "MainTree") -> BtTree:
    """Give `root`'s nodes their uids, pre-order from 1 (as BT.CPP does)."""
    nodes: list[BtNode] = []
    stack = [root]
    while stack:
        node = stack.pop()
        nodes.append(node)
        node.uid = len(nodes)
        stack.extend(reversed(node.children))
    return BtTree(root, nodes, tree_id)


def from_behaviour(root: py_trees.behaviour.Behaviour, tree_id: str = "MainTree") -> BtTree:
    """The BT.CPP view of a live py_trees tree (keys: the behaviours' uuids)."""
    def build(node: py_trees.behaviour.Behaviour) -> BtNode:
        d = describe(node)
        return BtNode(0, d["tag"], d["kind"], node.name, d["ports"], node.id,
                      [build(c) for c in node.children])

    return number(build(root), tree_id)


def from_state(state: Any, tree_id: str = "MainTree") -> BtTree | None:
    """The BT.CPP view of a `TreeState` (a tree rebuilt from trace records; keys: trace
    ids). A node recorded without ``bt`` (a trace from an older gridbt; `replay_btlog`
    refuses those) is taken as a leaf named by its class. None while there is no tree."""
    roots = state.children.get(None) or []
    if not roots:
        return None

    def build(nid: int) -> BtNode:
        node = state.nodes[nid]
        d = state.bt.get(nid) or {"tag": _custom(node.kind), "kind": "Action", "ports": {}}
        return BtNode(0, str(d["tag"]), str(d["kind"]), node.name, dict(d.get("ports") or {}),
                      nid, [build(c) for c in state.children.get(nid, [])])

    return number(build(roots[0]), tree_id)
