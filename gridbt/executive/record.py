"""A tick's trace record (one JSON line of the trace, also what recorders read), built
from the run's state, and the questions the record answers: where the mission stands,
which behaviour runs, the line a behaviour last acted on, the blocked edges."""

from __future__ import annotations

from typing import Any

from py_trees.common import Status

from gridbt.bt.context import LINE, PLAN, PROGRESS, REPLANS, Progress
from gridbt.executive.state import RunState, _round, power_state
from gridbt.perception.observation import LineObservation
from gridbt.telemetry.trace import map_info


class TickRecords(RunState):
    """The record of a tick, and what it says, read from the run's state."""

    def progress(self) -> dict[str, Any]:
        """Where the mission stands: last node passed, next node, edge, stops done and left,
        and whether the leg being driven was re-planned (the trace's `progress`)."""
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
        return {"last_node": last, "next_node": nxt,
                "edge": list(nav.edge) if nav.edge else None,
                "stop": prog.stops[min(prog.current, total - 1)] if total else None,
                "stops_done": done, "stops_left": total - done,
                "replanned": int(REPLANS.read(self.bb)) > prog.replans_then}

    def active_name(self) -> str | None:
        """Name of the behaviour that is running now (the tree's tip)."""
        tip = self.tree.root.tip()
        return tip.name if tip is not None else None

    @property
    def line(self) -> LineObservation | None:
        """The line observation a behaviour last acted on (blackboard `line`)."""
        obs: LineObservation | None = LINE.read(self.bb)
        return obs


    def _plain_record(self) -> dict[str, Any]:
        """The few keys every record has, from plain values (nothing that can fail)."""
        sp = self.context.setpoint
        now = self.end_time if self.end_time is not None else self.context.clock.now()
        return {"t": _round(now - self.start_time, 3), "tick": self.ticks,
                "status": self.status.name, "setpoint": [sp.vx, sp.vy, sp.omega],
                "node": self.nav.node, "reason": self.outcome.reason, "error": self.error}

    def _build_record(self) -> dict[str, Any]:
        ctx = self.context
        now = self.end_time if self.end_time is not None else ctx.clock.now()
        rec: dict[str, Any] = {
            "t": _round(now - self.start_time, 3),
            "tick": self.ticks,
            "status": self.status.name,
            "active": self.active_name(),
            "setpoint": [_round(ctx.setpoint.vx), _round(ctx.setpoint.vy),
                         _round(ctx.setpoint.omega)],
            "node": self.nav.node,
            "edge": list(self.nav.edge) if self.nav.edge else None,
            "progress": self.progress(),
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
        if self.truth is not None and self.path:
            rec["truth"] = [_round(self.path[-1][0]), _round(self.path[-1][1])]
            if self.truth_phi_deg is not None:
                rec["truth_phi_deg"] = _round(self.truth_phi_deg)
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
        if self.final_truth:     # the last record: ground truth once at rest
            rec.update(self.final_truth)
            rec["rest"] = self.rest
        rec.update(self.tree_trace.keys(self.tree.root))
        if self.ticks == 1:
            rec["map"] = map_info(self.mission, "truth" if self.truth is not None else "odometry")
            rec.update(self.first_info)
        return rec
