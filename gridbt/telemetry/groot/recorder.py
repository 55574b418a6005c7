"""`--btlog`: trace records in, Groot2 log files out (the same for a run and its replay).

A run's tick observer and `gridbt replay` feed the same trace records (the tree keys of
gridbt.telemetry.trace) to a `BtlogRecorder`, so both write the same transitions. Per
record, the tree is rebuilt (`TreeState`), numbered as BT.CPP numbers it, and ticked
once by BT.CPP's rules (gridbt.telemetry.groot.ticking) with each leaf returning the
status gridbt recorded for it; the transitions that tick makes are written, stamped with
the record's mission time.

- A record whose root is INVALID (the executive stopped the tree: a guard's safe stop,
  a signal, an error) is BT.CPP's `haltTree()`: every node still active goes to IDLE.
- A record that only repeats a finished tree (no status changes) is no tick.
- A BT.CPP tree cannot change shape, so a re-plan (a new Route subtree) ends the log:
  the tree is halted there, and the log goes on in a new file, `NAME-2.btlog`,
  `NAME-3.btlog`, …, whose XML is the tree with its new route.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gridbt.errors import InputError
from gridbt.telemetry.groot.btlog import BtlogFile
from gridbt.telemetry.groot.model import BtTree, from_state
from gridbt.telemetry.groot.ticking import LEAVES, BtTicker, replay_code
from gridbt.telemetry.groot.xml import tree_xml
from gridbt.telemetry.trace import TreeState

if TYPE_CHECKING:
    from gridbt.executive.record import TickRecord


def segment_path(path: str, n: int) -> str:
    """The n-th file of a log (n from 1): `run.btlog`, `run-2.btlog`, …"""
    if n == 1:
        return path
    p = Path(path)
    return str(p.with_name(f"{p.stem}-{n}{p.suffix}"))


class BtlogRecorder:
    """Writes Groot2 logs from trace records (module doc); a tick observer too."""

    def __init__(self, path: str, first_usec: int | None = None) -> None:
        self.path = path
        self.first_usec = first_usec
        self.state = TreeState()
        self.tree: BtTree | None = None
        self.ticker: BtTicker | None = None
        self.file: BtlogFile | None = None
        self.paths: list[str] = []
        self._root_done = False

    def __call__(self, record: TickRecord) -> None:
        """Tick observer: this tick's record, as the trace has it."""
        self.feed(dict(record.trace))

    def feed(self, rec: dict[str, Any]) -> None:
        """Take one trace record in; write what BT.CPP would log for it."""
        t = float(rec.get("t") or 0.0)
        usec = int(round(t * 1e6))
        if self.first_usec is None:
            self.first_usec = int(time.time() * 1e6) - usec
        if self.state.apply(rec) or self.tree is None:
            self._new_segment(usec)
        if self.tree is None or self.ticker is None or self.file is None:
            return
        root = self.state.status.get(self.tree.root.key, "INVALID")
        if root == "INVALID":
            self.ticker.halt()
            self._root_done = False
        elif self._root_done and not rec.get("changes"):
            return
        else:
            returns = {n.uid: replay_code(self.state.status.get(n.key, "INVALID"))
                       for n in self.tree.nodes if n.kind in LEAVES}
            self.ticker.tick(returns)
            self._root_done = root in ("SUCCESS", "FAILURE")
        self.file.write(usec, self.ticker.transitions)
        self.ticker.transitions.clear()

    def _new_segment(self, usec: int) -> None:
        if self.ticker is not None and self.file is not None:
            self.ticker.halt()
            self.file.write(usec, self.ticker.transitions)
            self.file.close()
        tree = from_state(self.state)
        self.tree = tree
        if tree is None:
            return
        self.ticker = BtTicker(tree)
        path = segment_path(self.path, len(self.paths) + 1)
        assert self.first_usec is not None
        self.file = BtlogFile(path, tree_xml(tree), self.first_usec)
        self.paths.append(path)
        self._root_done = False

    def close(self) -> list[str]:
        """Close the file being written; the paths written, in order."""
        if self.file is not None:
            self.file.close()
        return list(self.paths)


def replay_btlog(trace: str, out: str) -> list[str]:
    """`gridbt replay TRACE --btlog OUT`: the trace's records through a `BtlogRecorder`.
    The log's first timestamp is when the run started: the trace file's last change less
    the last record's mission time."""
    import os

    from gridbt.telemetry.replay.run import read_records

    records = read_records(trace)
    tree = [n for rec in records[:1] for n in rec.get("tree") or []]
    if not tree:
        raise InputError(f"{trace}: the trace has no tree (written by an older gridbt): "
                         "no Groot2 log can be made from it")
    if not all(isinstance(n.get("bt"), dict) for n in tree):
        raise InputError(f"{trace}: the trace's tree does not say what BehaviorTree.CPP "
                         "would call its nodes (written by an older gridbt): run the "
                         "mission again with --btlog")
    last = float(records[-1].get("t") or 0.0)
    recorder = BtlogRecorder(out, first_usec=int((os.path.getmtime(trace) - last) * 1e6))
    try:
        for rec in records:
            recorder.feed(rec)
    finally:
        paths = recorder.close()
    return paths
