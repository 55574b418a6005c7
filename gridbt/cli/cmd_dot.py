"""`gridbt dot`: the mission tree as a Graphviz graph."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from gridbt.cli.common import EXIT_OK, about_mission, check_output
from gridbt.errors import InputError


def cmd_dot(args: argparse.Namespace) -> int:
    """Render the mission's tree, with the planned route expanded, as Graphviz dot."""
    from gridbt.bt.tree import build_tree
    from gridbt.mission.legs import plan_mission
    from gridbt.mission.loading import load_mission

    xml = bool(args.output) and args.output.lower().endswith(".xml")
    if args.output:
        check_output("-o", args.output, (*DOT_SUFFIXES, "xml"))
        if not xml:
            check_graphviz("-o", args.output)
    mission = load_mission(args.mission, args.set)
    with about_mission(mission):
        mission, legs = plan_mission(mission, ties=False)
    root = build_tree(mission, leg_motions=[leg.motions for leg in legs]).root
    if not args.output:
        sys.stdout.write(tree_dot(root).to_string())
        return EXIT_OK
    if xml:
        from gridbt.telemetry.groot.export import write_tree_xml

        write_tree_xml(root, args.output)
        return EXIT_OK
    write_dot(root, args.output)
    return EXIT_OK


#: Output types of `--plot` (matplotlib) and of `dot -o` / `run --dot` (pydot, Graphviz).
PLOT_SUFFIXES = ("png", "svg", "pdf", "jpg", "jpeg")
DOT_SUFFIXES = ("dot", "gv", "svg", "png", "pdf")


def check_graphviz(flag: str, out: str) -> None:
    """.svg/.png/.pdf need Graphviz's `dot` program: say so before anything runs."""
    import shutil

    suffix = out.rsplit(".", 1)[-1].lower()
    if suffix not in ("dot", "gv") and shutil.which("dot") is None:
        raise InputError(f"{flag} {out}: rendering .{suffix} needs Graphviz's `dot`, "
                         "which is not installed (apt-get install graphviz); "
                         f"{flag} FILE.dot works without it")


def tree_dot(root: Any, statuses: bool = False) -> Any:
    """The tree as a pydot graph (see gridbt.telemetry.dot)."""
    from gridbt.telemetry.dot import tree_dot as build

    return build(root, statuses=statuses)


def write_dot(root: Any, out: str, statuses: bool = False) -> None:
    """Write a tree as .dot (pydot), or .svg/.png/.pdf through Graphviz's `dot`."""
    graph = tree_dot(root, statuses)
    suffix = out.rsplit(".", 1)[-1].lower()
    try:
        if suffix in ("dot", "gv"):
            with open(out, "w", encoding="utf-8") as fh:
                fh.write(graph.to_string())
        else:
            graph.write(out, format=suffix)
    except OSError as exc:
        raise InputError(f"{out}: cannot write: {exc.strerror or exc}") from None
    print(f"wrote {out}", file=sys.stderr)


def add_dot(sub: Any) -> None:
    p = sub.add_parser("dot", help="render the mission tree as Graphviz dot")
    p.add_argument("mission")
    p.add_argument("-o", "--output", metavar="FILE",
                   help=".dot (default stdout), .svg or .png; .xml: BehaviorTree.CPP v4 XML "
                        "for Groot2")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a mission key")
    p.set_defaults(func=cmd_dot)
