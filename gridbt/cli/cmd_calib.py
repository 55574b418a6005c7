"""`gridbt calib`: project, unproject, fit and rehearse a camera calibration."""

from __future__ import annotations

import argparse
import math
import os
import sys
from typing import Any

from gridbt.cli.common import EXIT_FAILED, EXIT_OK, Parser, check_output, emit_json, number_arg
from gridbt.errors import InputError


# ----- gridbt calib / gridbt vision -----------------------------------------------------
def cmd_calib_project(args: argparse.Namespace) -> int:
    """Robot-frame floor point (mm) -> pixel."""
    from gridbt.perception.camera import CameraModel

    model = CameraModel.load(args.calib)
    _warn_unplaced(model)
    uv = model.project((args.x, args.y))
    if uv is None:
        return _calib_error(args, f"({args.x:g}, {args.y:g}) mm is behind the camera")
    if args.json:
        emit_json({"u": uv[0], "v": uv[1]})
    else:
        print(f"u {uv[0]:.3f}  v {uv[1]:.3f}")
    return EXIT_OK


def cmd_calib_unproject(args: argparse.Namespace) -> int:
    """Pixel -> robot-frame floor point (mm)."""
    from gridbt.perception.camera import CameraModel

    model = CameraModel.load(args.calib)
    model.check_pixel(args.u, args.v)
    _warn_unplaced(model)
    p = model.unproject((args.u, args.v))
    if p is None:
        return _calib_error(args, f"pixel ({args.u:g}, {args.v:g}) has no floor point "
                                  "(its ray does not meet the floor in front of the camera)")
    if args.json:
        emit_json({"x_mm": p[0], "y_mm": p[1]})
    else:
        print(f"x {p[0]:.1f} mm  y {p[1]:.1f} mm")
    return EXIT_OK


def _calib_error(args: argparse.Namespace, message: str) -> int:
    print(f"gridbt: error: {message}", file=sys.stderr)
    if args.json:
        emit_json({"error": message})
    return EXIT_FAILED


def _warn_unplaced(model: Any) -> None:
    if not model.placed:
        print(f"gridbt: warning: {model.source}: the board's place on the floor was not "
              "measured (calib fit --origin-unknown): floor points are relative to the "
              "board's first corner, not the robot", file=sys.stderr)


def cmd_calib_fit(args: argparse.Namespace) -> int:
    """Checkerboard images -> calibration file."""
    from gridbt.perception.calibrate import fit, parse_board, read_image
    from gridbt.perception.camera import CameraModel

    if args.origin_unknown and (args.origin_mm is not None or args.rotation_deg is not None):
        raise InputError("calib fit: --origin-unknown cannot be combined with --origin-mm or "
                         "--rotation-deg")
    if not args.origin_unknown:
        for flag, value, what in (
                ("--origin-mm X Y", args.origin_mm, "where the board's first corner lies, "
                 "seen from the robot centre (mm, x forward, y left)"),
                ("--rotation-deg A", args.rotation_deg, "how the board is turned on the floor")):
            if value is None:
                raise InputError(f"calib fit: {flag} is required: {what}; measure it as in "
                                 "docs/calibration.md, or pass --origin-unknown to write a file "
                                 "marked uncalibrated")
    board = parse_board(args.board)
    check_output("-o", args.output, ("yaml", "yml"))
    paths = list(args.images)
    if args.extrinsic and args.extrinsic not in paths:
        paths.append(args.extrinsic)
    ext = paths.index(args.extrinsic) if args.extrinsic else len(paths) - 1
    intrinsics = CameraModel.load(args.intrinsics) if args.intrinsics else None
    origin = None if args.origin_unknown else tuple(args.origin_mm)
    model, report = fit([read_image(p) for p in paths], board, args.square, names=paths,
                        intrinsics=intrinsics, extrinsic=ext, origin_mm=origin,
                        rotation_deg=args.rotation_deg, frame=args.frame)
    try:
        model.save(args.output)
    except OSError as exc:
        raise InputError(f"{args.output}: cannot write ({exc.strerror or exc})") from None
    for w in report.warnings:
        print(f"gridbt: warning: {w}", file=sys.stderr)
    if not model.placed:
        print(f"gridbt: warning: {args.output} is marked uncalibrated (--origin-unknown): "
              "missions refuse it; floor points below are relative to the board's first "
              "corner", file=sys.stderr)
    checks = [{"u": u, "v": v, "x_mm": _finite(x), "y_mm": _finite(y)}
              for u, v, x, y in report.checks]
    if args.json:
        emit_json({"rms_px": report.rms_px, "extrinsic_rms_px": report.extrinsic_rms_px,
                   "views": report.views, "origin_px": list(report.origin_px),
                   "row_end_px": list(report.row_end_px), "checks": checks,
                   "uncalibrated": not model.placed, "warnings": report.warnings,
                   "output": args.output})
        return EXIT_OK
    (u0, v0), (u1, v1) = report.origin_px, report.row_end_px
    print(f"board in {paths[ext]}: first corner at pixel ({u0:.1f}, {v0:.1f}), the first row "
          f"ends at pixel ({u1:.1f}, {v1:.1f}) (corner {board[0]})")
    print(f"RMS reprojection error {report.rms_px:.3f} px over {report.views} view(s); "
          f"floor view {report.extrinsic_rms_px:.3f} px")
    frame = "board frame" if not model.placed else "x forward, y left of the robot centre"
    print(f"check pixels (floor point, mm, {frame}):")
    for c in checks:
        where = ("no floor point" if c["x_mm"] is None else
                 f"x {c['x_mm']:7.1f}  y {c['y_mm']:7.1f}")
        print(f"  pixel ({c['u']:g}, {c['v']:g})".ljust(22) + where)
    print(f"wrote {args.output}")
    return EXIT_OK


def _finite(x: float) -> float | None:
    return round(float(x), 1) if math.isfinite(x) else None


def cmd_calib_synth(args: argparse.Namespace) -> int:
    """Render the images of a calibration session through a calibration file's camera."""
    from gridbt.hw.sim.checkerboard import synth_session
    from gridbt.perception.calibrate import parse_board
    from gridbt.perception.camera import CameraModel

    cols, rows = parse_board(args.board)
    out = os.path.abspath(args.output)
    if not os.path.isdir(os.path.dirname(out)):
        raise InputError(f"-o {args.output}: folder {os.path.dirname(args.output) or '.'} "
                         "does not exist")
    model = CameraModel.load(args.calib)
    placement = None if args.origin_mm is None else (tuple(args.origin_mm), args.rotation_deg)
    if (args.origin_mm is None) != (args.rotation_deg is None):
        raise InputError("calib synth: give --origin-mm and --rotation-deg together (or "
                         "neither, for a board centred in the view)")
    session = synth_session(model, cols, rows, args.square, args.views, args.output,
                            placement=placement, seed=args.seed)
    if args.json:
        emit_json(session.to_json())
        return EXIT_OK
    print(f"wrote {len(session.views)} hand-held views and {session.floor} "
          f"({model.width}x{model.height}, board {cols}x{rows}, {args.square:g} mm squares)")
    print("the board on the floor, as a tape measure gives it (mm from the robot centre, "
          "x forward, y left):")
    for (u, v), (x, y) in zip(session.corner_px, session.corner_mm, strict=True):
        print(f"  corner at pixel ({u:.1f}, {v:.1f})".ljust(32) + f"x {x:7.1f}  y {y:7.1f}")
    return EXIT_OK


def cmd_calib_markers(args: argparse.Namespace) -> int:
    """Print a sheet (PNG or PDF) of a grid's node markers at true size."""
    from gridbt.config.yamlfile import read_yaml
    from gridbt.mission.loading import load_mission
    from gridbt.world.gridfile import grid_from_data
    from gridbt.world.marker_sheet import write_sheet

    check_output("-o", args.output, ("png", "pdf"))
    data = read_yaml(args.grid)
    grid = (load_mission(args.grid).grid if isinstance(data, dict) and "grid" in data
            else grid_from_data(data, args.grid))
    if grid.markers is None or not len(grid.markers):
        raise InputError(f"{args.grid}: the grid has no `markers:` (node: code) to print")
    files = write_sheet(grid.markers, args.output)
    if args.json:
        emit_json({"files": [str(f) for f in files], "markers": len(grid.markers),
                   "dictionary": grid.markers.dictionary})
        return EXIT_OK
    print(f"wrote {len(grid.markers)} markers ({grid.markers.dictionary}) on {len(files)} "
          f"file(s): {', '.join(str(f) for f in files)}; print at 100 % and check a side "
          "with a ruler")
    return EXIT_OK


#: Floor coordinates and board placements on the command line are within ±FLOOR_MM.
FLOOR_MM = 100_000.0


def cmd_calib_check(args: argparse.Namespace) -> int:
    """Drive the straight line ahead of the mission's start and back; print the estimate."""
    from gridbt.app.calib_check import check_mission, report
    from gridbt.app.runner import RunOptions, check_route, run_mission
    from gridbt.cli.common import about_mission

    mission, line = check_mission(args.mission, args.set)
    with about_mission(mission):
        planned = check_route(mission)
    summary, _ = run_mission(mission, RunOptions(planned=planned))
    out = report(summary)
    if args.json:
        emit_json(out)
    else:
        print(f"calib check: {' → '.join(line)} and back: {out['status']}"
              + (f" ({out['reason']}: {out['detail']})" if out["reason"] else ""))
        c = out["calibration_check"] or {}
        def f(key: str, unit: str) -> str:
            v = c.get(key)
            return "-" if v is None else f"{v:+g} {unit}"
        print(f"  camera height error {f('height_error_mm', 'mm')}, pitch error "
              f"{f('pitch_error_deg', '°')}, yaw error {f('yaw_error_deg', '°')} "
              f"({c.get('nodes', 0)} nodes, {c.get('sightings', 0)} sightings, scatter "
              f"{c.get('raw_scatter_mm')} → {c.get('scatter_mm')} mm, "
              f"{'sound' if c.get('sound') else 'not sound'})")
        print(f"  frame delay {out['frame_delay_ms']} ms "
              f"({'measured' if (out['frame_delay'] or {}).get('measured') else 'not measured'})")
    return EXIT_OK if summary.status == "SUCCESS" or summary.reason == "calibration off" \
        else EXIT_FAILED


def add_calib(sub: Any) -> None:
    p = sub.add_parser("calib", help="camera calibration: project, unproject, fit, synth, "
                       "markers, check")
    cs = p.add_subparsers(dest="calib_command", required=True, parser_class=Parser)
    pr = cs.add_parser("project", help="robot-frame floor point (mm) -> pixel")
    pr.add_argument("calib")
    pr.add_argument("x", type=number_arg(-FLOOR_MM, FLOOR_MM, "mm"), help="mm forward")
    pr.add_argument("y", type=number_arg(-FLOOR_MM, FLOOR_MM, "mm"), help="mm left")
    pr.add_argument("--json", action="store_true", help="print one JSON object")
    pr.set_defaults(func=cmd_calib_project)
    un = cs.add_parser("unproject", help="pixel -> robot-frame floor point (mm)")
    un.add_argument("calib")
    un.add_argument("u", type=number_arg(-1e5, 1e5, "px"),
                    help="pixel column (0 = left), inside the calibration's image")
    un.add_argument("v", type=number_arg(-1e5, 1e5, "px"),
                    help="pixel row (0 = top), inside the calibration's image")
    un.add_argument("--json", action="store_true", help="print one JSON object")
    un.set_defaults(func=cmd_calib_unproject)
    fi = cs.add_parser("fit", help="fit a calibration file from checkerboard images")
    fi.add_argument("images", nargs="+", metavar="IMAGE")
    fi.add_argument("--board", required=True, metavar="COLSxROWS", help="inner corners, e.g. 9x6")
    fi.add_argument("--square", required=True, type=number_arg(0, 1000, "mm", lo_open=True),
                    metavar="MM", help="square size, mm")
    fi.add_argument("--origin-mm", nargs=2, type=number_arg(-FLOOR_MM, FLOOR_MM, "mm"),
                    metavar=("X", "Y"), help="required: where the board's first corner lies, "
                    "seen from the robot centre, mm")
    fi.add_argument("--rotation-deg", type=number_arg(-360, 360, "deg"), metavar="A",
                    help="required: the board's turn, P_board = Rz(A)·(P_robot − origin); "
                    "A = −(direction of the first row, CCW from forward)")
    fi.add_argument("--origin-unknown", action="store_true",
                    help="the board's place was not measured: write a file marked "
                    "uncalibrated (missions refuse it)")
    fi.add_argument("--frame", choices=("right_forward", "rep103"), default="rep103",
                    help="robot frame of --origin-mm/--rotation-deg (rep103: x fwd, y left)")
    fi.add_argument("--intrinsics", metavar="FILE", help="reuse the intrinsics of this file")
    fi.add_argument("--extrinsic", metavar="IMAGE",
                    help="the view with the board on the floor (default: the last image)")
    fi.add_argument("-o", "--output", required=True, metavar="CALIB", help="file to write")
    fi.add_argument("--json", action="store_true", help="print one JSON object")
    fi.set_defaults(func=cmd_calib_fit)
    sy = cs.add_parser("synth", help="render a calibration session's images (to rehearse)")
    sy.add_argument("calib", help="the camera to render through (a calibration file)")
    sy.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write")
    sy.add_argument("--board", default="6x4", metavar="COLSxROWS",
                    help="inner corners (6x4: 7x5 squares)")
    sy.add_argument("--square", type=number_arg(0, 1000, "mm", lo_open=True), default=30.0,
                    metavar="MM", help="square size, mm (30)")
    sy.add_argument("--views", type=number_arg(3, 100, integer=True), default=12, metavar="N",
                    help="hand-held views (12)")
    sy.add_argument("--origin-mm", nargs=2, type=number_arg(-FLOOR_MM, FLOOR_MM, "mm"),
                    metavar=("X", "Y"), help="where the floor board's corner (0, 0) lies "
                    "(default: the board centred in the view)")
    sy.add_argument("--rotation-deg", type=number_arg(-360, 360, "deg"), metavar="A",
                    help="the floor board's turn, as for calib fit")
    sy.add_argument("--seed", type=number_arg(0, 2**31 - 1, integer=True), default=0,
                    help="random poses and noise (0)")
    sy.add_argument("--json", action="store_true", help="print one JSON object")
    sy.set_defaults(func=cmd_calib_synth)
    mk = cs.add_parser("markers", help="print a sheet of a grid's node markers (PNG/PDF)")
    mk.add_argument("grid", help="a grid file (or a mission, for its grid)")
    mk.add_argument("-o", "--output", required=True, metavar="SHEET",
                    help="file to write: .png (A4 pages at 300 dpi) or .pdf")
    mk.add_argument("--json", action="store_true", help="print one JSON object")
    mk.set_defaults(func=cmd_calib_markers)
    ck = cs.add_parser("check", help="drive the straight line ahead of a mission's start and "
                       "back; print the camera's height, pitch and yaw error and frame delay")
    ck.add_argument("mission")
    ck.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a mission key")
    ck.add_argument("--json", action="store_true", help="print one JSON object")
    ck.set_defaults(func=cmd_calib_check)
