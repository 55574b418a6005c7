"""The records of a tick, built from the run's state: the observers' `TickRecord`
(record.py) and the trace's JSON record, and the questions they answer (where the mission
stands, which behaviour runs, the line a behaviour last acted on, the route driven)."""

from __future__ import annotations

from types import MappingProxyType
from typing import Any

from py_trees.common import Status

from gridbt.bt.context import FRAME, LINE, PLAN, PROGRESS, REPLANS, Progress
from gridbt.executive.record import TickRecord, Where
from gridbt.executive.state import RunState, _round, power_state
from gridbt.perception.observation import LineObservation
from gridbt.telemetry.trace import map_info


class RecordMaker(RunState):
    """The record of a tick, and what it says, read from the run's state."""

    def progress(self) -> Where:
        """Where the mission stands: last node passed, next node, edge, stops done and left,
        and whether the leg being driven was re-planned."""
        nav = self.nav
        prog: Progress = PROGRESS.read(self.bb)
        plan = PLAN.read(self.bb)
        route = list(plan.route) if plan is not None else []
        nxt: str | None
        if nav.edge is not None:
            last, nxt = nav.edge
        else:
            last = nav.node
            nxt = route[route.index(last) + 1] if last in route[:-1] else None
        done = prog.done if self.mission.stops else int(self.status == Status.SUCCESS)
        total = len(prog.stops)
        return Where(last, nxt, nav.edge,
                     prog.stops[min(prog.current, total - 1)] if total else None,
                     done, total - done, int(REPLANS.read(self.bb)) > prog.replans_then)

    def active_name(self) -> str | None:
        """Name of the behaviour that is running now (the tree's tip)."""
        tip = self.tree.root.tip()
        return tip.name if tip is not None else None

    @property
    def line(self) -> LineObservation | None:
        """The line observation a behaviour last acted on (blackboard `line`)."""
        obs: LineObservation | None = LINE.read(self.bb)
        return obs

    def current_route(self) -> list[str]:
        """The route being driven: the last one installed in the tree (after re-plans)."""
        routes = getattr(self.mtree, "routes", None)
        if routes:
            return list(routes[-1])
        plan = PLAN.read(self.bb)
        return list(plan.route) if plan is not None else []

    def _now(self) -> float:
        return self.end_time if self.end_time is not None else self.context.clock.now()

    def _tick_record(self, trace: dict[str, Any]) -> TickRecord:
        """The observers' record of this tick, around its trace record."""
        ctx, nav = self.context, self.nav
        routes = [tuple(r) for r in getattr(self.mtree, "routes", []) or []]
        legs = list(getattr(self.mtree, "route_legs", []) or [0] * len(routes))
        return TickRecord(
            t=self._now() - self.start_time, tick=self.ticks, status=self.status,
            reason=self.outcome.reason, error=self.error, active=self.active_name(),
            setpoint=ctx.setpoint, sensors=self.sensors, line=self.line,
            frame=FRAME.read(self.bb),
            events=tuple(MappingProxyType(dict(e)) for e in ctx.events),
            progress=self.progress(), node=nav.node, edge=nav.edge,
            heading=float(nav.heading), paused=ctx.operator.paused,
            replans=int(REPLANS.read(self.bb)), route=tuple(self.current_route()),
            routes=tuple(routes), route_legs=tuple(legs),
            blocked=tuple(self.blocked_edges), mission=self.mission, tree=self.tree.root,
            trace=MappingProxyType(trace))

    def _plain_record(self) -> dict[str, Any]:
        """The few keys every record has, from plain values (nothing that can fail)."""
        sp = self.context.setpoint
        return {"t": _round(self._now() - self.start_time, 3), "tick": self.ticks,
                "status": self.status.name, "setpoint": [sp.vx, sp.vy, sp.omega],
                "node": self.nav.node, "reason": self.outcome.reason, "error": self.error}

    def _build_record(self) -> dict[str, Any]:
        """This tick's trace record (without the ground truth, which its scorer adds)."""
        ctx = self.context
        rec: dict[str, Any] = {
            "t": _round(self._now() - self.start_time, 3),
            "tick": self.ticks,
            "status": self.status.name,
            "active": self.active_name(),
            "setpoint": [_round(ctx.setpoint.vx), _round(ctx.setpoint.vy),
                         _round(ctx.setpoint.omega)],
            "node": self.nav.node,
            "edge": list(self.nav.edge) if self.nav.edge else None,
            "progress": self.progress().to_json(),
        }
        s = self.sensors
        if s is not None:
            rec["sensors"] = {
                "odom": [_round(s.odometry.x), _round(s.odometry.y), _round(s.odometry.phi_deg)],
                "vel": [_round(s.velocity.vx), _round(s.velocity.vy), _round(s.velocity.omega)],
                "bumper": s.bumper,
                "battery_v": _round(s.battery_v, 3),
                "min_distance_m": _round(min(s.distances_m), 3) if s.distances_m else None,
            }
            if "ext_power" in s.extra:   # a Robotino 4 (REST): external power and chargers
                rec["sensors"]["power"] = power_state(s.extra)
        obs = self.line
        if obs is not None:
            rec["line"] = {
                "lost": obs.lost,
                "offset_mm": None if obs.offset_mm is None else _round(obs.offset_mm),
                "heading_deg": None if obs.heading_deg is None else _round(obs.heading_deg),
                "crossing": obs.crossing_seen,
                "quality": _round(obs.quality, 3),
                "points_px": [[_round(u), _round(v)] for u, v in obs.points_px],
                "stamp": None if obs.stamp is None else _round(obs.stamp - self.start_time, 4),
            }
        if ctx.events:
            rec["events"] = ctx.events
        if self.status != Status.RUNNING:
            rec["reason"] = self.outcome.reason
            if self.error:
                rec["error"] = self.error
        rec.update(self.tree_trace.keys(self.tree.root))
        if self.ticks == 1:
            rec["map"] = map_info(self.mission,
                                  "truth" if self.ground_truth is not None else "odometry")
            rec.update(self.first_info)
        return rec
