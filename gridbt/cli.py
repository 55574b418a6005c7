"""The command line: parse, call, print, exit code (0 ok, 1 mission failed, 2 bad input)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from typing import Any

from gridbt import __version__
from gridbt.errors import GridbtError, InputError

EXIT_OK, EXIT_FAILED, EXIT_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors as exit 2 with one line, like every other bad input."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError(f"{self.prog}: {message}")


def emit_json(obj: Any) -> None:
    """Print exactly one JSON object on stdout."""
    print(json.dumps(obj, ensure_ascii=False))


# ----- gridbt plan ----------------------------------------------------------------------
def cmd_plan(args: argparse.Namespace) -> int:
    """Plan a route for a mission and print route, cost, motions and ties."""
    from gridbt.mission import load_mission
    from gridbt.motions import route_motions
    from gridbt.planning import plan

    mission = load_mission(args.mission, args.set)
    planner = args.planner or mission.planner
    result = plan(mission, planner)
    motions = route_motions(mission.grid, result.route, mission.start.heading,
                            mission.goal.heading).motions if result.ok else []
    if args.json:
        emit_json({
            "planner": planner, "route": result.route, "cost": result.cost,
            "motions": motions, "ties": result.ties, "expanded": result.expanded,
            **({} if result.ok else {"error": result.reason}),
        })
    elif result.ok:
        print(f"{mission.name}: {planner} route {' '.join(result.route) or '(already there)'}"
              f"  cost {result.cost:g}  ({result.expanded} nodes expanded)")
        print(f"motions: {' '.join(motions) or '(none)'}")
        for tie in result.ties:
            print(f"tie:     {' '.join(tie)}  cost {result.cost:g}")
    else:
        print(f"{mission.name}: no route: {result.reason}", file=sys.stderr)
    return EXIT_OK if result.ok else EXIT_FAILED


def _add_plan(sub: Any) -> None:
    p = sub.add_parser("plan", help="plan a route and print it")
    p.add_argument("mission")
    p.add_argument("--planner", help="override the mission's planner")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a mission key")
    p.set_defaults(func=cmd_plan)


#: Each entry adds one sub-command to the parser.
COMMANDS: list[Callable[[Any], None]] = [_add_plan]


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gridbt", description=__doc__)
    parser.add_argument("--version", action="version", version=f"gridbt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point: every gridbt error becomes one line on stderr and an exit code."""
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args))
    except InputError as exc:
        print(f"gridbt: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except GridbtError as exc:
        print(f"gridbt: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("gridbt: interrupted", file=sys.stderr)
        return EXIT_FAILED
    except BrokenPipeError:
        return EXIT_FAILED
