"""`gridbt plan`: a mission's route, its cost, motions and ties, without moving anything."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from gridbt.cli.common import EXIT_FAILED, EXIT_OK, about_mission, emit_json
from gridbt.errors import ConfigError


# ----- gridbt plan ----------------------------------------------------------------------
def cmd_plan(args: argparse.Namespace) -> int:
    """Plan a mission's route (or, with stops, every leg) and print route, cost, motions
    and ties; a route over a diagonal edge is printed with why it cannot be driven."""
    from gridbt.mission.legs import plan_legs
    from gridbt.mission.loading import heading_name, load_mission
    from gridbt.planning.registry import planner_named
    from gridbt.planning.searches import failure_name

    if args.planner is not None:
        planner_named(args.planner, "--planner")
    mission = load_mission(args.mission, args.set)
    planner = args.planner or mission.planner
    with about_mission(mission):
        legs = plan_legs(mission, planner, drivable=False)
    ok = all(leg.result.ok for leg in legs)
    failed = next((leg.result for leg in legs if not leg.result.ok), None)
    undrivable = next((leg.undrivable for leg in legs if leg.undrivable), None)
    if isinstance(undrivable, ConfigError) and mission.source:
        undrivable = undrivable.with_source(str(mission.source))
    why = None if undrivable is None else str(undrivable)
    total = sum(leg.result.cost for leg in legs) if ok else None
    route: list[str] = []
    for leg in legs:
        route += leg.result.route[1:] if route and leg.result.route[:1] == route[-1:] \
            else leg.result.route
    motions = None if why else [m.kind for leg in legs for m in leg.motions]
    if args.json:
        obj: dict[str, Any] = {
            "planner": planner, "route": route, "cost": total, "motions": motions,
            "ties": legs[0].result.ties if not mission.stops else [],
            "expanded": sum(leg.result.expanded for leg in legs)}
        if mission.stops:
            obj["order"] = mission.order
            obj["legs"] = [{"from": leg.node, "to": leg.stop.node,
                            "route": leg.result.route,
                            "cost": leg.result.cost if leg.result.ok else None,
                            "motions": [m.kind for m in leg.motions],
                            "ties": leg.result.ties, "expanded": leg.result.expanded}
                           for leg in legs]
        if why:
            obj["undrivable"] = why
        if failed is not None:
            obj["error"] = failed.reason
        emit_json(obj)
    elif not mission.stops and ok:
        result = legs[0].result
        print(f"{mission.name}: {planner} route {' '.join(result.route) or '(already there)'}"
              f"  cost {result.cost:g}  ({result.expanded} nodes expanded)")
        print(f"motions: {' '.join(motions or []) or '(none)'}" if not why
              else f"motions: none, the route cannot be driven: {why}")
        for tie in result.ties:
            print(f"tie:     {' '.join(tie)}  cost {result.cost:g}")
        if result.ties_truncated:
            print(f"(more ties exist; only the first {len(result.ties)} are listed)")
    elif mission.stops:
        order = "" if mission.order == "as_given" else \
            f", order {mission.order} (as given: " \
            f"{' '.join(s.node for s in sorted(mission.stops, key=lambda s: s.given))})"
        print(f"{mission.name}: {planner}, {len(mission.stops)} stops{order}")
        for n, leg in enumerate(legs, start=1):
            stop = leg.stop
            extras = [f"face {heading_name(stop.heading)}"] if stop.heading is not None else []
            extras += [f"wait {stop.wait_s:g} s"] if stop.wait_s else []
            extras += [a.name for a in stop.actions]
            head = f"leg {n} {leg.node} → {stop.node}" + (f" ({', '.join(extras)})"
                                                           if extras else "")
            if not leg.result.ok:
                print(f"{head}: {failure_name(leg.result)}")
                continue
            kinds = " ".join(m.kind for m in leg.motions) or "(none)"
            print(f"{head}: route {' '.join(leg.result.route) or '(already there)'}  cost "
                  f"{leg.result.cost:g}  motions {kinds if not leg.undrivable else '-'}")
            for tie in leg.result.ties:
                print(f"  tie:   {' '.join(tie)}  cost {leg.result.cost:g}")
        if ok:
            print(f"total cost {total:g}")
        if why:
            print(f"the route cannot be driven: {why}")
    if failed is not None and not args.json:
        why = failed.reason if failure_name(failed) != "no route" else \
            f"no route: {failed.reason}"
        print(f"gridbt: error: {mission.source}: {why}", file=sys.stderr)
    return EXIT_OK if ok else EXIT_FAILED


def add_plan(sub: Any) -> None:
    p = sub.add_parser("plan", help="plan a route and print it")
    p.add_argument("mission")
    from gridbt.planning.registry import PLANNERS

    p.add_argument("--planner", choices=list(PLANNERS),
                   help="override the mission's planner: " + ", ".join(PLANNERS))
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a mission key")
    p.set_defaults(func=cmd_plan)
