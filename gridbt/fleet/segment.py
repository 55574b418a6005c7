"""One drive along the released base as a gridbt mission: the robot's node and heading as
its start, every node a stop (the vehicle runs the order's actions, `gridbt.fleet.actions`;
a drive ends where one of them needs the robot standing), only the order's edges open in
the grid (so the tree drives exactly the edges ordered), `maxSpeed` as the cruise cap, no
re-plans (the master does traffic). The vehicle's tracker turns the tree's events back
into order progress."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from gridbt.fleet.actions import blocks_driving
from gridbt.fleet.orders import HeldOrder, OrderNode
from gridbt.mission.loading import Mission, Pose2, StartPose, Stop


@dataclass
class Segment:
    """The mission for one base and which order node each of its stops is."""

    mission: Mission
    stop_nodes: list[OrderNode]


def base_nodes(held: HeldOrder) -> list[OrderNode]:
    """The released nodes from where the robot stands (held.nodes[0]) to the base's end."""
    out = []
    for n in held.nodes:
        if not n.released:
            break
        out.append(n)
    return out


def segment_nodes(held: HeldOrder) -> list[OrderNode]:
    """The nodes one drive goes through: from where the robot stands along the base up to
    the first node where it has to stand for an action (a SOFT or HARD action of the node
    or of the edge leaving it), else to the base's end."""
    base = base_nodes(held)
    for i in range(1, len(base)):
        leaving = held.edges[i].actions if i < len(base) - 1 else []
        if blocks_driving(base[i].actions) or blocks_driving(leaving):
            return base[:i + 1]
    return base


def remaining_base_m(held: HeldOrder | None, mission: Mission, along_m: float) -> float:
    """How far the robot is from its base's end, m: the base edges left, less `along_m`
    driven on the first of them."""
    if held is None:
        return 0.0
    base = base_nodes(held)
    total = 0.0
    for edge in held.edges[:max(0, len(base) - 1)]:
        e = mission.grid.edge(edge.start, edge.end)
        total += (e.length_mm if e is not None else 0.0) / 1000.0
    return max(0.0, total - along_m) if len(base) > 1 else 0.0


def has_horizon(held: HeldOrder | None) -> bool:
    return held is not None and any(not n.released for n in held.nodes)


def build_segment(mission: Mission, held: HeldOrder, heading: float) -> Segment:
    """The gridbt mission driving `segment_nodes(held)` from where the robot stands; every
    node a stop with no actions of its own (the vehicle runs the order's actions)."""
    base = segment_nodes(held)
    edges = held.edges[:len(base) - 1]
    stops = [Stop(n.node_id, None, 0.0, (), given=i) for i, n in enumerate(base[1:])]
    stop_nodes = list(base[1:])
    grid = mission.grid
    ordered = {(e.start, e.end) for e in edges}
    others = [(e.src, e.dst) for e in grid.edges() if (e.src, e.dst) not in ordered]
    grid = grid.with_rules(closed=others)
    control = mission.control
    caps = [e.max_speed_m_s * 1000.0 for e in edges if e.max_speed_m_s is not None]
    if caps:
        control = replace(control, speed_mm_s=max(min(control.speed_mm_s, *caps),
                                                  control.min_speed_mm_s))
    seg = replace(mission, grid=grid, start=StartPose(base[0].node_id, heading),
                  goal=Pose2(stops[-1].node), stops=tuple(stops), order="as_given",
                  ends_at_goal=False, control=control,
                  executive=replace(mission.executive, max_time_s=86400.0),
                  replan=replace(mission.replan, max=0))
    return Segment(seg, stop_nodes)


def heading_towards(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.degrees(math.atan2(b[1] - a[1], b[0] - a[0]))
