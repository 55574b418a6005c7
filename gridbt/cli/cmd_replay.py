"""`gridbt replay`: a recorded trace as a page, a GIF or an MCAP file."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from gridbt.cli.common import EXIT_OK, check_output, progress_printer
from gridbt.errors import InputError

#: What `-o` writes: a page or an animation (MCAP has its own flag).
REPLAY_SUFFIXES = ("html", "htm", "gif")


def cmd_replay(args: argparse.Namespace) -> int:
    """A recorded trace as an HTML page, an animated GIF and/or an MCAP file."""
    from pathlib import Path

    from gridbt.telemetry.replay.run import load_trace

    if not args.output and not args.mcap and not args.btlog:
        raise InputError("replay: nothing to write (give -o RUN.html, -o RUN.gif, --mcap "
                         "RUN.mcap or --btlog RUN.btlog)")
    # every output is checked as `run` and `dot` check theirs, before the trace is read
    for out in args.output or []:
        if out.lower().endswith(".mcap"):
            raise InputError(f"-o {out}: MCAP is written with --mcap {out}")
        check_output("-o", out, REPLAY_SUFFIXES)
    if args.mcap:
        check_output("--mcap", args.mcap, ("mcap",))
    if args.btlog:
        if Path(args.btlog).suffix.lower() != ".btlog":
            raise InputError(f"--btlog {args.btlog}: Groot2 opens only .btlog files")
        check_output("--btlog", args.btlog, ("btlog",))
    mission = None
    if args.mission:
        from gridbt.mission.loading import load_mission

        mission = load_mission(args.mission)
    if args.btlog:  # from the trace's tree keys alone (no map needed)
        from gridbt.telemetry.groot.recorder import replay_btlog

        for path in replay_btlog(args.trace, args.btlog):
            print(f"wrote {path}", file=sys.stderr)
        if not args.output and not args.mcap:
            return EXIT_OK
    run = load_trace(args.trace, mission)
    for warning in run.warnings:
        print(f"gridbt: warning: {warning}", file=sys.stderr)
    for out in args.output or []:
        if Path(out).suffix.lower() == ".gif":
            from gridbt.telemetry.replay.gif import write_gif

            frames = write_gif(run, out, progress=progress_printer(f"-o {out}", "frames"))
            print(f"wrote {out} ({frames} frames)", file=sys.stderr)
        else:
            from gridbt.telemetry.replay.page import write_page

            write_page(run, out)
            print(f"wrote {out} ({len(run.ticks)} ticks)", file=sys.stderr)
    if args.mcap:
        from gridbt.telemetry.recording import trace_to_mcap

        ticks = trace_to_mcap(run, args.mcap)
        print(f"wrote {args.mcap} ({ticks} ticks)", file=sys.stderr)
    return EXIT_OK


def add_replay(sub: Any) -> None:
    p = sub.add_parser("replay", help="a recorded trace as an HTML page, a GIF or MCAP")
    p.add_argument("trace", metavar="TRACE.jsonl")
    p.add_argument("-o", "--output", action="append", metavar="RUN.html|RUN.gif",
                   help="write a self-contained page (.html) or an animation (.gif)")
    p.add_argument("--mcap", metavar="RUN.mcap", help="write the trace as MCAP for Foxglove")
    p.add_argument("--btlog", metavar="RUN.btlog",
                   help="write the trace as Groot2's log (BT.CPP FileLogger2)")
    p.add_argument("--mission", metavar="MISSION",
                   help="the mission, for the map of a trace from an older gridbt")
    p.set_defaults(func=cmd_replay)
