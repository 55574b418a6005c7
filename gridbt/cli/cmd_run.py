"""`gridbt run`: run a mission on the simulator or a robot and print its summary."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from gridbt.cli.cmd_dot import DOT_SUFFIXES, PLOT_SUFFIXES, check_graphviz, write_dot
from gridbt.cli.common import (
    EXIT_FAILED,
    EXIT_OK,
    about_mission,
    check_output,
    emit_json,
)
from gridbt.telemetry.outputs import warn_output


# ----- gridbt run / gridbt dot --------------------------------------------------------
def cmd_run(args: argparse.Namespace) -> int:
    """Run a mission on the simulator or the robot; exit 0 on SUCCESS, 1 on FAILURE.

    SIGINT, SIGTERM and SIGHUP stay in gridbt's hands until the summary is printed
    (`signals_held`): whatever their rhythm, a run that began ends with its summary and
    exit 1."""
    from gridbt.app.runner import signals_held

    with signals_held(ignore_after=getattr(args, "whole_process", False)):
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    from gridbt.app.runner import RunOptions, check_route, run_mission
    from gridbt.bt.context import Operator
    from gridbt.mission.loading import load_mission
    from gridbt.operator.channel import ControlServer, check_path
    from gridbt.operator.keys import KEYS_HELP, KeyReader

    # every output and input is checked before anything is opened or moves
    for flag, path, suffixes in (("--trace", args.trace, ("jsonl", "json", "txt")),
                                 ("--plot", args.plot, PLOT_SUFFIXES),
                                 ("--dot", args.dot, DOT_SUFFIXES),
                                 ("--btlog", args.btlog, ("btlog",))):
        if path:
            check_output(flag, path, suffixes, devices=flag == "--trace")
    if args.dot:
        check_graphviz("--dot", args.dot)
    if args.control:
        check_path(args.control)
    if args.foxglove:
        from gridbt.telemetry.recording import parse_listen

        parse_listen(args.foxglove)  # an address of this machine, before anything opens
    mission = load_mission(args.mission, args.set)
    with about_mission(mission):
        planned = check_route(mission)
    operator = Operator()
    options = RunOptions(trace=args.trace, plot=args.plot, realtime=args.realtime,
                         operator=operator, planned=planned)
    control = ControlServer(operator, args.control)
    recorder = None
    keys = KeyReader(operator)
    live = None
    btlog = groot = None
    try:
        control.open()
        if args.btlog:
            from gridbt.telemetry.groot.recorder import BtlogRecorder

            btlog = BtlogRecorder(args.btlog)
            options.observers.append(btlog)
        if args.groot:
            from gridbt.telemetry.groot.server import open_groot  # noqa: F401

            groot = open_groot(args.groot)
            options.observers.append(groot)
            options.notes.append(f"Groot2: connect to {groot.address}")
        if args.mcap or args.foxglove:
            from gridbt.telemetry.recording import open_recorder

            recorder = open_recorder(args.mcap, args.foxglove)
            options.observers.append(recorder)
        options.observers.append(control)
        options.first_record["control"] = control.path
        ctl = f"gridbt ctl {control.path}"
        # said once the robot is open, just before the first tick
        options.notes.append(f"keys: {KEYS_HELP}; or {ctl} pause|resume|quit|status"
                             if keys.available else
                             f"keys are off (stdin is not a terminal); to pause, resume or "
                             f"stop: {ctl} pause|resume|quit, or Ctrl-C / kill -TERM "
                             f"{os.getpid()}")
        if not args.json and sys.stdout.isatty() and not args.no_display:
            from gridbt.operator.display import LiveDisplay

            live = LiveDisplay()
            options.observers.append(live)
        control.start()
        keys.start()
        with about_mission(mission):
            if live is not None:
                with live:
                    summary, ex = run_mission(mission, options)
            else:
                summary, ex = run_mission(mission, options)
    finally:
        keys.close()
        control.close()
        if recorder is not None:
            recorder.close()
        if groot is not None:
            groot.close()
        if btlog is not None:
            for path in btlog.close():
                print(f"wrote {path}", file=sys.stderr)
    if args.dot:
        try:
            write_dot(ex.tree.root, args.dot, statuses=True)
        except Exception as exc:  # noqa: BLE001 - an output never loses the mission
            warn_output("--dot", args.dot, exc)
    if args.json:
        emit_json(summary.to_json())
    elif summary.status == "SUCCESS":
        how = (f"({' '.join(summary.motions)})" if not summary.replans else
               f"({summary.replans} re-plan{'s' if summary.replans > 1 else ''})")
        print(f"sequence finished, robot at destination {summary.final_node}: "
              f"route {' '.join(summary.driven_route)} {how} in "
              f"{summary.time_s:.1f} s, {summary.distance_mm:.0f} mm"
              + (f", cross-track rms {summary.cross_track_rms_mm:.1f} mm"
                 f" max {summary.cross_track_max_mm:.1f} mm"
                 if summary.cross_track_rms_mm is not None else ""))
    else:
        detail = summary.extra.get("detail")
        detail = f": {detail.splitlines()[-1]}" if detail else ""
        print(f"gridbt: mission failed: {summary.reason}{detail} (after {summary.time_s:.1f} s, "
              f"at {summary.final_node or 'an edge'})", file=sys.stderr)
    return EXIT_OK if summary.status == "SUCCESS" else EXIT_FAILED


def add_run(sub: Any) -> None:
    p = sub.add_parser("run", help="run a mission (simulator by default)")
    p.add_argument("mission")
    p.add_argument("--trace", metavar="FILE.jsonl", help="write one JSON record per tick")
    p.add_argument("--plot", metavar="FILE.png", help="write a figure of the run")
    p.add_argument("--json", action="store_true", help="print one JSON summary object")
    p.add_argument("--realtime", action="store_true", help="run the simulator in wall time")
    p.add_argument("--no-display", action="store_true", help="no live display on a terminal")
    p.add_argument("--dot", metavar="FILE", help="write the final tree (after re-plans) as dot")
    p.add_argument("--mcap", metavar="FILE.mcap", help="record the run for Foxglove (MCAP)")
    p.add_argument("--foxglove", metavar="[HOST:]PORT",
                   help="serve the run live to Foxglove (WebSocket; host 127.0.0.1 by default)")
    p.add_argument("--btlog", metavar="FILE.btlog", help="write Groot2's log (BT.CPP FileLogger2)")
    p.add_argument("--groot", metavar="[HOST:]PORT",
                   help="serve the run live to Groot2 (ZMQ, port 1667 by default in Groot2; "
                        "host 127.0.0.1 unless named; needs gridbt[groot])")
    p.add_argument("--control", metavar="PATH",
                   help="listen for gridbt ctl on this Unix socket (default: one in a private "
                        "temporary folder, printed at start)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a mission key")
    p.set_defaults(func=cmd_run)
