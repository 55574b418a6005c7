"""`gridbt dot MISSION -o tree.xml`: the mission tree, route expanded, as BT.CPP v4 XML."""

from __future__ import annotations

import sys

import py_trees

from gridbt.errors import InputError
from gridbt.telemetry.groot.model import from_behaviour
from gridbt.telemetry.groot.xml import tree_xml


def write_tree_xml(root: py_trees.behaviour.Behaviour, out: str) -> None:
    """Write `root` as BT.CPP v4 XML (with `_uid`s and the TreeNodesModel) to `out`."""
    text = tree_xml(from_behaviour(root))
    try:
        with open(out, "w", encoding="utf-8") as fh:
            fh.write(text)
    except OSError as exc:
        raise InputError(f"{out}: cannot write: {exc.strerror or exc}") from None
    print(f"wrote {out}", file=sys.stderr)
