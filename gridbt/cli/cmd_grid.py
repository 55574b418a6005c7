"""`gridbt grid import | export`: Nav2 route graphs to grid files and back."""

from __future__ import annotations

import argparse
import json
from typing import Any

from gridbt.cli.common import EXIT_OK, Parser, check_output, emit_json
from gridbt.errors import ConfigError, InputError


# ----- gridbt grid import / export ---------------------------------------------------------
def cmd_grid_import(args: argparse.Namespace) -> int:
    """A Nav2 route graph (GeoJSON) to a grid file; prints what was left out."""
    from pathlib import Path

    from gridbt.world.gridfile import grid_data, grid_from_data
    from gridbt.world.nav2 import import_graph, loadable_yaml, read_geojson

    check_output("-o", args.output, ("yaml", "yml"))
    obj = read_geojson(args.geojson)
    # the collection's name (Nav2's sample graphs say "graph", `grid export` the grid's) so
    # that export then import keeps it; the output file's stem only when it has none
    named = obj.get("name") if isinstance(obj, dict) else None
    name = named if isinstance(named, str) and named.strip() else Path(args.output).stem
    try:
        data, dropped = import_graph(obj, name)
        grid = grid_from_data(data)
    except ConfigError as exc:
        raise exc.with_source(args.geojson) from None
    out = grid_data(grid)
    header = [f"Imported from {Path(args.geojson).name} (a Nav2 route graph) by gridbt grid "
              "import.", *(["Left out:"] + [f"  {d}" for d in dropped] if dropped else [])]
    _write_text("-o", args.output, loadable_yaml(out, header, args.geojson))
    edges = len(grid.src)
    if args.json:
        emit_json({"output": args.output, "nodes": len(grid), "edges": edges,
                   "dropped": dropped})
    else:
        print(f"{args.output}: grid {grid.name}, {len(grid)} nodes, {edges} edges "
              f"from {args.geojson}")
        for d in dropped:
            print(f"left out: {d}")
    return EXIT_OK


def cmd_grid_export(args: argparse.Namespace) -> int:
    """A grid file to a Nav2 route graph (GeoJSON, metres)."""
    from gridbt.world.gridfile import load_grid
    from gridbt.world.nav2 import export_graph

    check_output("-o", args.output, ("geojson", "json"))
    grid = load_grid(args.grid)
    obj, dropped = export_graph(grid)
    _write_text("-o", args.output, json.dumps(obj, indent=2, ensure_ascii=False) + "\n")
    edges = len(grid.src)
    if args.json:
        emit_json({"output": args.output, "nodes": len(grid), "edges": edges,
                   "dropped": dropped})
    else:
        print(f"{args.output}: {len(grid)} nodes, {edges} edges from {args.grid}")
        for d in dropped:
            print(f"left out: {d}")
    return EXIT_OK


def _write_text(flag: str, path: str, text: str) -> None:
    try:
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)
    except OSError as exc:
        raise InputError(f"{flag} {path}: cannot write: {exc.strerror}") from None


def add_grid(sub: Any) -> None:
    p = sub.add_parser("grid", help="grid files from and to Nav2 route graphs (GeoJSON)")
    gs = p.add_subparsers(dest="grid_command", required=True, parser_class=Parser)
    im = gs.add_parser("import", help="a Nav2 route graph (GeoJSON, metres) to a grid file")
    im.add_argument("geojson", metavar="FILE.geojson")
    im.add_argument("-o", "--output", required=True, metavar="GRID.yaml", help="file to write")
    im.add_argument("--json", action="store_true", help="print one JSON object")
    im.set_defaults(func=cmd_grid_import)
    ex = gs.add_parser("export", help="a grid file to a Nav2 route graph (GeoJSON, metres)")
    ex.add_argument("grid", metavar="GRID.yaml")
    ex.add_argument("-o", "--output", required=True, metavar="FILE.geojson",
                    help="file to write")
    ex.add_argument("--json", action="store_true", help="print one JSON object")
    ex.set_defaults(func=cmd_grid_export)
