"""A recorded run read back from its JSONL trace: the map, and per tick what a viewer shows.

Works on any gridbt trace: a trace from before the tree keys has no tree to show and
needs the mission for its map (`load_trace(path, mission=...)`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gridbt.errors import InputError
from gridbt.telemetry.replay.records import Bad, check_map, check_on_map, read_trace
from gridbt.telemetry.trace import TreeState, map_info

#: Events a viewer lists (with their level: info, warning, error).
WARNING_EVENTS = {"guard", "obstacle", "blocked", "line lost", "contact", "backing off",
                  "paused", "replanned", "recovery sweep"}
ERROR_EVENTS = {"failure", "no route", "stop failed", "interrupt failed"}


def event_level(kind: str) -> str:
    """info, warning or error: how loud an event is in a viewer."""
    if kind in ERROR_EVENTS:
        return "error"
    return "warning" if kind in WARNING_EVENTS else "info"


def event_text(event: dict[str, Any]) -> str:
    """One line for an event: its kind and its data (``blocked: edge D→G``)."""
    parts = []
    for key, value in event.items():
        if key in ("event", "t"):
            continue
        if isinstance(value, list) and all(isinstance(v, str) for v in value):
            value = "→".join(value)
        elif isinstance(value, list) and all(isinstance(v, list) for v in value):
            value = ", ".join("→".join(str(n) for n in v) for v in value)
        parts.append(f"{key} {value}")
    result: str = event["event"] + (": " + ", ".join(parts) if parts else "")
    return result


@dataclass
class Tick:
    """One record of the trace, as a viewer needs it."""

    index: int
    record: dict[str, Any]
    pose: tuple[float, float, float | None] | None   # x, y mm, heading deg (truth or odometry)
    odom: tuple[float, float, float] | None
    tree_version: int
    statuses: dict[int, str]


@dataclass
class ReplayRun:
    """The whole run: map, ticks, tree versions, routes and blocked edges over time."""

    source: str
    map: dict[str, Any]
    ticks: list[Tick]
    trees: list[list[dict[str, Any]]] = field(default_factory=list)  # structure versions
    routes: list[tuple[int, list[str]]] = field(default_factory=list)  # (tick index, route)
    #: per route: made by a re-plan of the leg being driven (True) or a leg's first plan
    replanned: list[bool] = field(default_factory=list)
    blocked: list[tuple[int, list[list[str]]]] = field(default_factory=list)
    events: list[tuple[int, dict[str, Any]]] = field(default_factory=list)
    #: what a viewer should say before drawing (a torn last record)
    warnings: list[str] = field(default_factory=list)

    @property
    def title(self) -> str:
        last = self.ticks[-1].record
        reason = f" ({last['reason']})" if last.get("reason") else ""
        return f"{self.map.get('name', self.source)}: {last.get('status', '?')}{reason}"

    def routes_at(self, i: int) -> list[list[str]]:
        """Routes planned up to tick index i (the last is the one being driven)."""
        return [r for j, r in self.routes if j <= i]

    def route_states_at(self, i: int) -> list[str]:
        """How to draw each route of `routes_at(i)` (see `route_states`)."""
        return route_states([r for (j, _), r in zip(self.routes, self.replanned, strict=True)
                             if j <= i])

    def blocked_at(self, i: int) -> list[list[str]]:
        out: list[list[str]] = [list(e) for e in self.map.get("blocked") or []]
        for j, edges in self.blocked:
            if j <= i:
                out = edges
        return out

    def duration_s(self) -> float:
        return float(self.ticks[-1].record["t"])


def route_states(replanned: list[bool]) -> list[str]:
    """How to draw the routes planned so far, given per route whether a re-plan made it:
    the last is "current"; one that a re-plan of its leg replaced is "abandoned"; one that
    the next leg's first plan followed is "done" (a stop mission's earlier legs)."""
    n = len(replanned)
    return ["current" if k == n - 1 else "abandoned" if replanned[k + 1] else "done"
            for k in range(n)]


def read_records(path: str | Path) -> list[dict[str, Any]]:
    """The trace's records, each checked for its types (`records.read_trace`); a missing
    file, a FIFO, a broken line or a non-trace is one clear error."""
    return [rec for _, rec in read_trace(path)[0]]


def _pose(rec: dict[str, Any], source: str) -> tuple[float, float, float | None] | None:
    odom = (rec.get("sensors") or {}).get("odom")
    if source == "truth" and rec.get("truth"):
        x, y = rec["truth"][:2]
        phi = rec.get("truth_phi_deg")
        if phi is None and odom:
            phi = odom[2]
        return float(x), float(y), None if phi is None else float(phi)
    if odom:
        return float(odom[0]), float(odom[1]), float(odom[2])
    return None


def load_trace(path: str | Path, mission: Any = None) -> ReplayRun:
    """Read a trace into a ReplayRun; `mission` gives the map of a trace that has none.

    The trace is untrusted input (`gridbt.telemetry.replay.records`): anything malformed is
    one InputError `FILE:LINE: ...`; a last record cut short is dropped with a warning
    (`ReplayRun.warnings`)."""
    numbered, warnings = read_trace(path)
    return replay_run(numbered, warnings, str(path), mission)


def replay_run(numbered: list[tuple[int, dict[str, Any]]], warnings: list[str], path: str,
               mission: Any = None) -> ReplayRun:
    """A ReplayRun from checked records with their line numbers (`records.parse_trace`)."""
    first_line, first = numbered[0]
    if "map" in first:
        mapping = first["map"]
        where = f"{path}:{first_line}"
    elif mission is not None:
        mapping = map_info(mission, "truth" if "truth" in first else "odometry")
        where = f"{path} (map from the mission)"
    else:
        raise InputError(f"{path}: this trace has no map (written by an older gridbt): "
                         "give the mission with --mission MISSION")
    try:
        check_map(mapping)
    except Bad as exc:
        raise InputError(f"{where}: {exc}") from None
    source = str(mapping.get("pose", "truth"))
    run = ReplayRun(source=str(path), map=mapping, ticks=[], warnings=warnings)
    state = TreeState()
    for i, (n, rec) in enumerate(numbered):
        try:
            check_on_map(rec, mapping["nodes"])
            changed = state.apply(rec)
        except (Bad, ValueError) as exc:
            raise InputError(f"{path}:{n}: {exc}") from None
        if changed or not run.trees:
            run.trees.append(state.snapshot() if state.nodes else [])
        odom = (rec.get("sensors") or {}).get("odom")
        run.ticks.append(Tick(index=i, record=rec, pose=_pose(rec, source),
                              odom=None if not odom else (float(odom[0]), float(odom[1]),
                                                          float(odom[2])),
                              tree_version=len(run.trees) - 1, statuses=dict(state.status)))
        for ev in rec.get("events") or []:
            run.events.append((i, ev))
            if ev["event"] in ("planned", "replanned") and ev.get("route"):
                run.routes.append((i, [str(n) for n in ev["route"]]))
                run.replanned.append(ev["event"] == "replanned")
            if ev["event"] == "blocked" and isinstance(ev.get("blocked"), list):
                run.blocked.append((i, [list(e) for e in ev["blocked"]]))
    return run
