"""The mission tree as a Graphviz graph (pydot): composite kinds, and statuses after a run.

py_trees' own `dot_tree` marks memory composites with `Ⓜ`, which Graphviz's default fonts
do not have (it prints a box), and has no status colours. Here each node says its kind in
words on a second line ("Sequence, memory"), the shape follows py_trees (box = Sequence,
octagon = Selector, ellipse = leaf) and, after a run, the fill says how it ended:
green SUCCESS, red FAILURE, yellow RUNNING, white not ticked (or reset by an interrupt).
"""

from __future__ import annotations

from typing import Any

import py_trees
import pydot
from py_trees.common import Status

#: Fill by status after a run.
STATUS_FILL = {Status.SUCCESS: "palegreen", Status.FAILURE: "lightsalmon",
               Status.RUNNING: "gold", Status.INVALID: "white"}
#: Fill by kind before a run (py_trees' colours).
KIND_FILL = {"Selector": "cyan", "Sequence": "orange", "Parallel": "gold"}
SHAPES = {"Selector": "octagon", "Sequence": "box", "Parallel": "parallelogram"}


def _kind(node: py_trees.behaviour.Behaviour) -> tuple[str, str]:
    """(kind name, second label line) of a behaviour."""
    for kind in ("Selector", "Sequence", "Parallel"):
        if isinstance(node, getattr(py_trees.composites, kind)):
            memory = getattr(node, "memory", None)
            extra = "" if memory is None else (", memory" if memory else ", no memory")
            return kind, kind + extra
    if isinstance(node, py_trees.decorators.Decorator):
        return "Decorator", type(node).__name__
    return "Leaf", ""


def tree_dot(root: py_trees.behaviour.Behaviour, statuses: bool = False) -> pydot.Dot:
    """The tree as a pydot graph; `statuses` colours each node by its status (after a run)."""
    graph = pydot.Dot(graph_type="digraph", ordering="out")
    graph.set_graph_defaults(fontname="Helvetica")
    graph.set_node_defaults(fontname="Helvetica", fontsize="10", style="filled")
    ids: dict[Any, str] = {}

    def add(node: py_trees.behaviour.Behaviour) -> None:
        name = f"n{len(ids)}"
        ids[node.id] = name
        kind, line2 = _kind(node)
        label = node.name + (f"\n{line2}" if line2 else "")
        if statuses:
            label += f"\n{node.status.name}"
            fill = STATUS_FILL[node.status]
        else:
            fill = KIND_FILL.get(kind, "ghostwhite" if kind == "Decorator" else "gray")
        graph.add_node(pydot.Node(name, label=_quote(label), shape=SHAPES.get(kind, "ellipse"),
                                  fillcolor=fill))
        if node.parent is not None and node.parent.id in ids:
            graph.add_edge(pydot.Edge(ids[node.parent.id], name))
        for child in getattr(node, "children", []) or []:
            add(child)

    add(root)
    return graph


def _quote(text: str) -> str:
    """A dot string literal: quotes and backslashes escaped, newlines as \\n."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
