"""The run's summary: what `gridbt run --json` prints, per stop and over the driven route."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from py_trees.common import Status

from gridbt.bt.context import MOTIONS, PLAN, REPLANS
from gridbt.executive.state import RunState, _round, power_state


@dataclass
class Summary:
    """What `gridbt run --json` prints."""

    status: str
    reason: str | None
    route: list[str]          # the last plan (after re-plans, from where it was made)
    driven_route: list[str]   # every node reached, in order, from the start
    motions: list[str]
    time_s: float
    distance_mm: float
    cross_track_rms_mm: float | None
    cross_track_max_mm: float | None
    replans: int
    ticks: int
    final_node: str | None
    final_heading_deg: float | None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out = {k: v for k, v in self.__dict__.items() if k != "extra"}
        out.update(self.extra)
        return out


class RunSummaries(RunState):
    """The summary of a run, read from its state once it has ended."""

    def summary(self) -> Summary:
        ok = self.status == Status.SUCCESS
        plan = PLAN.read(self.bb)
        motions = MOTIONS.read(self.bb) or []
        gt = self.ground_truth
        path = gt.path if gt is not None else self.odom_path
        distance = sum(math.dist(a, b) for a, b in zip(path, path[1:]))
        ct = gt.cross_track if gt is not None else []
        rms = math.sqrt(sum(d * d for d in ct) / len(ct)) if ct else None
        heading = None
        if gt is not None:
            heading = None if gt.truth_phi_deg is None else gt.truth_phi_deg % 360.0
        elif self.sensors is not None:
            heading = self.sensors.odometry.phi_deg % 360.0
        extra: dict[str, Any] = {"detail": None if ok else self.outcome.detail,
                                 "blocked_edges": [list(e) for e in self.blocked_edges],
                                 "contacts": self.contacts}
        if self.sensors is not None and "ext_power" in self.sensors.extra:
            extra["power"] = power_state(self.sensors.extra)  # a Robotino 4's, at the end
        route = list(plan.route) if plan is not None else []
        kinds = [m.kind for m in motions]
        if self.mission.stops:
            extra["stops"] = self.stop_summary()
            route, kinds = self.driven_route()
            route = route or (list(plan.route) if plan is not None else [])
        return Summary(
            status="SUCCESS" if ok else "FAILURE",
            reason=None if ok else (self.outcome.reason or "failed"),
            route=route,
            driven_route=list(self.nodes_reached),
            motions=kinds,
            time_s=_round((self.end_time if self.end_time is not None
                           else self.context.clock.now()) - self.start_time, 3),
            distance_mm=_round(distance, 1),
            cross_track_rms_mm=None if rms is None else _round(rms, 2),
            cross_track_max_mm=None if not ct else _round(max(ct), 2),
            replans=int(REPLANS.read(self.bb)),
            ticks=self.ticks,
            final_node=self.nav.node if self.nav.edge is None else None,
            final_heading_deg=None if heading is None else _round(heading, 2),
            extra={**extra,
                   "arrival": self.nav.arrival.how if self.nav.arrival is not None else None,
                   **self.context.self_check(),
                   **(gt.final_truth if gt is not None else {})},
        )

    def stop_summary(self) -> list[dict[str, Any]]:
        """Per stop, in visit order: its node, whether and when it was reached, the error."""
        reached = {a["stop"]: a for a in self.arrivals}
        truth = self.ground_truth.arrivals if self.ground_truth is not None else {}
        out = []
        for i, stop in enumerate(self.mission.destinations, start=1):
            got = reached.get(i)
            if got is not None and i in truth:
                got = {**got, **truth[i]}
            out.append({"stop": i, "node": stop.node, "reached": got is not None,
                        **({k: v for k, v in got.items() if k not in ("stop", "node")}
                           if got else {})})
        return out

    def driven_route(self) -> tuple[list[str], list[str]]:
        """The legs' last routes joined, and their motions (re-plans applied)."""
        last: dict[int, tuple[list[str], list[str]]] = {}
        for leg, route, kinds in zip(getattr(self.mtree, "route_legs", []),
                                     getattr(self.mtree, "routes", []),
                                     getattr(self.mtree, "route_motions", []), strict=False):
            last[leg] = (list(route), list(kinds))
        nodes: list[str] = []
        letters: list[str] = []
        for leg in sorted(last):
            route, kinds = last[leg]
            nodes += [n for i, n in enumerate(route) if not (i == 0 and nodes and nodes[-1] == n)]
            letters += kinds
        return nodes, letters
