"""One released base as a gridbt mission: the robot's node and heading as its start, every
base node a stop (with its node actions), only the order's edges open in the grid (so the
tree drives exactly the edges ordered), `maxSpeed` as the cruise cap, no re-plans (the
master does traffic). `SegmentTracker` turns the tree's events back into order progress."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from gridbt.errors import ConfigError
from gridbt.fleet.messages import VehicleRecord
from gridbt.fleet.orders import HeldOrder, OrderAction, OrderNode, OrderRefusal
from gridbt.mission.loading import Mission, Stop
from gridbt.mission.plugins import ActionEntry, PluginSpec, resolve_actions
from gridbt.world.pose import NodePose

#: gridbt's own node actions, by the action type a master names
BUILTIN_ACTIONS = ("wait", "snapshot", "signal")


def action_types(user: dict[str, str]) -> set[str]:
    return set(BUILTIN_ACTIONS) | set(user)


def action_specs(actions: list[OrderAction], user: dict[str, str],
                 base_dir: Path) -> tuple[PluginSpec, ...]:
    """The order's actions as gridbt node actions (`actionParameters` as their args); bad
    parameters are an orderError naming the action."""
    out: list[PluginSpec] = []
    for act in actions:
        entry = ActionEntry(use=user.get(act.action_type, act.action_type),
                            name=f"{act.action_type} {act.action_id}", args=dict(act.params))
        try:
            out += resolve_actions([entry], base_dir, f"action {act.action_id}")
        except ConfigError as exc:
            raise OrderRefusal("orderError", f"action {act.action_id} ({act.action_type}): "
                               f"{exc}", [("actionId", act.action_id)]) from None
    return out and tuple(out) or ()


@dataclass
class Segment:
    """The mission for one base and which order node each of its stops is."""

    mission: Mission
    stop_nodes: list[OrderNode]
    #: the actions run at each stop (by stop number - 1)
    stop_actions: list[list[str]] = field(default_factory=list)


def base_nodes(held: HeldOrder) -> list[OrderNode]:
    """The released nodes from where the robot stands (held.nodes[0]) to the base's end."""
    out = []
    for n in held.nodes:
        if not n.released:
            break
        out.append(n)
    return out


def pending(held: HeldOrder | None, rec: VehicleRecord) -> bool:
    """Is there something to do: a released node to drive to, or actions WAITING at the
    node the robot stands on?"""
    if held is None:
        return False
    base = base_nodes(held)
    if len(base) > 1:
        return True
    return bool(base) and any(_waiting(rec, a.action_id) for a in base[0].actions)


def _waiting(rec: VehicleRecord, action_id: str) -> bool:
    a = rec.action(action_id)
    return a is not None and a.status == "WAITING"


def build_segment(mission: Mission, held: HeldOrder, rec: VehicleRecord, heading: float,
                  user_actions: dict[str, str]) -> Segment:
    """The gridbt mission driving the released base of `held` from where the robot stands."""
    base = base_nodes(held)
    edges = held.edges[:len(base) - 1]
    stops: list[Stop] = []
    stop_nodes: list[OrderNode] = []
    stop_actions: list[list[str]] = []
    for i, node in enumerate(base):
        acts = [a for a in node.actions if _waiting(rec, a.action_id)]
        if i == 0 and not acts:
            continue
        specs = action_specs(acts, user_actions, mission.base_dir)
        stops.append(Stop(node.node_id, None, 0.0, specs, given=len(stops)))
        stop_nodes.append(node)
        stop_actions.append([a.action_id for a in acts])
    grid = mission.grid
    ordered = {(e.start, e.end) for e in edges}
    others = [(e.src, e.dst) for e in grid.edges() if (e.src, e.dst) not in ordered]
    grid = grid.with_rules(closed=others)
    control = mission.control
    caps = [e.max_speed_m_s * 1000.0 for e in edges if e.max_speed_m_s is not None]
    if caps:
        control = replace(control, speed_mm_s=max(min(control.speed_mm_s, *caps),
                                                  control.min_speed_mm_s))
    seg = replace(mission, grid=grid, start=NodePose(base[0].node_id, heading),
                  goal=NodePose(stops[-1].node), stops=tuple(stops), order="as_given",
                  ends_at_goal=False, control=control,
                  executive=replace(mission.executive, max_time_s=86400.0),
                  replan=replace(mission.replan, max=0))
    return Segment(seg, stop_nodes, stop_actions)


def heading_towards(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.degrees(math.atan2(b[1] - a[1], b[0] - a[0]))
