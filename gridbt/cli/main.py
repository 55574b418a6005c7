"""The command line: parse, call, print, exit code (0 ok, 1 mission failed, 2 bad input)."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
from collections.abc import Callable, Iterator
from typing import Any

from gridbt import __version__
from gridbt.errors import ConfigError, GridbtError, InputError

EXIT_OK, EXIT_FAILED, EXIT_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors as exit 2 with one line, like every other bad input."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sub = self.prog.removeprefix("gridbt").strip()
        raise InputError(f"{sub + ': ' if sub else ''}{message} (see {self.prog} --help)")


_emitted = False


def emit_json(obj: Any) -> None:
    """Print exactly one JSON object on stdout."""
    global _emitted
    _emitted = True
    print(json.dumps(obj, ensure_ascii=False))


def _number(lo: float, hi: float, unit: str = "", integer: bool = False,
            lo_open: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite number within [lo, hi] (or (lo, hi] when lo_open)."""

    def parse(text: str) -> float:
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected {'a whole number' if integer else 'a number'}, got {text!r}") from None
        if not (math.isfinite(value) and (value > lo if lo_open else value >= lo)
                and value <= hi):
            span = (f"more than {lo:g} and at most {hi:g}" if lo_open
                    else f"from {lo:g} to {hi:g}")
            raise argparse.ArgumentTypeError(f"expected {span}{unit and ' ' + unit}, got {text}")
        return value

    parse.__name__ = "number"
    return parse


@contextlib.contextmanager
def _about(mission: Any) -> Iterator[None]:
    """Errors found while planning a loaded mission name its file (and key, when known)."""
    try:
        yield
    except ConfigError as exc:
        if not mission.source:
            raise
        raise exc.with_source(str(mission.source)) from None
    except InputError as exc:
        text = str(exc)
        if not mission.source or text.startswith("-"):  # about an option, not the file
            raise
        raise InputError(f"{mission.source}: {text}") from None


def check_output(flag: str, path: str, suffixes: tuple[str, ...],
                 devices: bool = False) -> None:
    """Refuse an output path whose folder is missing or whose type is not written; with
    `devices`, a writable character device (/dev/null, a terminal) is taken as it is."""
    import os.path
    import stat

    if devices:
        try:
            mode = os.stat(path).st_mode
        except OSError:
            mode = 0
        if stat.S_ISCHR(mode):
            if not os.access(path, os.W_OK):
                raise InputError(f"{flag} {path}: not writable")
            return
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise InputError(f"{flag} {path}: is a folder, expected a file name")
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise InputError(f"{flag} {path}: exists and is not writable")
    if not os.path.isdir(folder):
        raise InputError(f"{flag} {path}: folder {os.path.dirname(path) or '.'} does not exist")
    if not os.access(folder, os.W_OK):
        raise InputError(f"{flag} {path}: folder {os.path.dirname(path) or '.'} is not writable")
    suffix = path.rsplit(".", 1)[-1].lower() if "." in os.path.basename(path) else ""
    if suffix not in suffixes:
        what = f"cannot write .{suffix} files" if suffix else "no file type suffix"
        raise InputError(f"{flag} {path}: {what} (use {', '.join('.' + s for s in suffixes)})")


# ----- gridbt plan ----------------------------------------------------------------------
def cmd_plan(args: argparse.Namespace) -> int:
    """Plan a mission's route (or, with stops, every leg) and print route, cost, motions
    and ties; a route over a diagonal edge is printed with why it cannot be driven."""
    from gridbt.mission.legs import plan_legs
    from gridbt.mission.loading import heading_name, load_mission
    from gridbt.planning.searches import planner_named

    if args.planner is not None:
        planner_named(args.planner, "--planner")
    mission = load_mission(args.mission, args.set)
    planner = args.planner or mission.planner
    with _about(mission):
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
                print(f"{head}: no route")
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
        print(f"gridbt: error: {mission.source}: no route: {failed.reason}", file=sys.stderr)
    return EXIT_OK if ok else EXIT_FAILED


def _add_plan(sub: Any) -> None:
    p = sub.add_parser("plan", help="plan a route and print it")
    p.add_argument("mission")
    from gridbt.planning.searches import PLANNERS

    p.add_argument("--planner", choices=list(PLANNERS),
                   help="override the mission's planner: " + ", ".join(PLANNERS))
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a mission key")
    p.set_defaults(func=cmd_plan)


# ----- gridbt run / gridbt dot --------------------------------------------------------
def cmd_run(args: argparse.Namespace) -> int:
    """Run a mission on the simulator or the robot; exit 0 on SUCCESS, 1 on FAILURE."""
    from gridbt.app.runner import RunOptions, check_route, run_mission
    from gridbt.bt.context import Operator
    from gridbt.mission.loading import load_mission
    from gridbt.operator.channel import ControlServer, check_path
    from gridbt.operator.keys import KEYS_HELP, KeyReader

    # every output and input is checked before anything is opened or moves
    for flag, path, suffixes in (("--trace", args.trace, ("jsonl", "json", "txt")),
                                 ("--plot", args.plot, PLOT_SUFFIXES),
                                 ("--dot", args.dot, DOT_SUFFIXES)):
        if path:
            check_output(flag, path, suffixes, devices=flag == "--trace")
    if args.dot:
        _check_graphviz("--dot", args.dot)
    if args.control:
        check_path(args.control)
    mission = load_mission(args.mission, args.set)
    with _about(mission):
        check_route(mission)
    operator = Operator()
    options = RunOptions(trace=args.trace, plot=args.plot, realtime=args.realtime,
                         operator=operator)
    control = ControlServer(operator, args.control)
    recorder = None
    keys = KeyReader(operator)
    live = None
    try:
        control.open()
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
        with _about(mission):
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
    if args.dot:
        _write_dot(ex.tree.root, args.dot, statuses=True)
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


def _add_run(sub: Any) -> None:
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
    p.add_argument("--control", metavar="PATH",
                   help="listen for gridbt ctl on this Unix socket (default: one in a private "
                        "temporary folder, printed at start)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a mission key")
    p.set_defaults(func=cmd_run)


def cmd_replay(args: argparse.Namespace) -> int:
    """A recorded trace as an HTML page, an animated GIF and/or an MCAP file."""
    from pathlib import Path

    from gridbt.telemetry.replay.run import load_trace

    if not args.output and not args.mcap:
        raise InputError("replay: nothing to write (give -o RUN.html, -o RUN.gif or --mcap "
                         "RUN.mcap)")
    for out in [*(args.output or []), *([args.mcap] if args.mcap else [])]:
        suffix = Path(out).suffix.lower()
        if out != args.mcap and suffix not in (".html", ".htm", ".gif"):
            raise InputError(f"-o {out}: unknown format {suffix or '(none)'} "
                             "(use .html or .gif; --mcap for MCAP)")
        if not Path(out).resolve().parent.is_dir():
            raise InputError(f"{out}: cannot write: no such directory")
    mission = None
    if args.mission:
        from gridbt.mission.loading import load_mission

        mission = load_mission(args.mission)
    run = load_trace(args.trace, mission)
    for out in args.output or []:
        if Path(out).suffix.lower() == ".gif":
            from gridbt.telemetry.replay.gif import write_gif

            frames = write_gif(run, out)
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


def _add_replay(sub: Any) -> None:
    p = sub.add_parser("replay", help="a recorded trace as an HTML page, a GIF or MCAP")
    p.add_argument("trace", metavar="TRACE.jsonl")
    p.add_argument("-o", "--output", action="append", metavar="RUN.html|RUN.gif",
                   help="write a self-contained page (.html) or an animation (.gif)")
    p.add_argument("--mcap", metavar="RUN.mcap", help="write the trace as MCAP for Foxglove")
    p.add_argument("--mission", metavar="MISSION",
                   help="the mission, for the map of a trace from an older gridbt")
    p.set_defaults(func=cmd_replay)


def cmd_dot(args: argparse.Namespace) -> int:
    """Render the mission's tree, with the planned route expanded, as Graphviz dot."""
    from gridbt.bt.tree import build_tree
    from gridbt.mission.legs import plan_legs
    from gridbt.mission.loading import load_mission

    if args.output:
        check_output("-o", args.output, DOT_SUFFIXES)
        _check_graphviz("-o", args.output)
    mission = load_mission(args.mission, args.set)
    with _about(mission):
        legs = plan_legs(mission, ties=False)
    root = build_tree(mission, leg_motions=[leg.motions for leg in legs]).root
    if not args.output:
        sys.stdout.write(tree_dot(root).to_string())
        return EXIT_OK
    _write_dot(root, args.output)
    return EXIT_OK


#: Output types of `--plot` (matplotlib) and of `dot -o` / `run --dot` (pydot, Graphviz).
PLOT_SUFFIXES = ("png", "svg", "pdf", "jpg", "jpeg")
DOT_SUFFIXES = ("dot", "gv", "svg", "png", "pdf")


def _check_graphviz(flag: str, out: str) -> None:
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


def _write_dot(root: Any, out: str, statuses: bool = False) -> None:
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


def _add_dot(sub: Any) -> None:
    p = sub.add_parser("dot", help="render the mission tree as Graphviz dot")
    p.add_argument("mission")
    p.add_argument("-o", "--output", metavar="FILE", help=".dot (default stdout), .svg or .png")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a mission key")
    p.set_defaults(func=cmd_dot)


# ----- gridbt hw ------------------------------------------------------------------------
#: `hw check` flags that are shorthands for `--set` on the hardware section
_HW_FLAGS = (("port", "hardware.base.port"), ("host", "hardware.base.host"),
             ("url", "hardware.base.url"), ("camera_url", "hardware.camera.url"),
             ("user", "hardware.camera.user"), ("password_env", "hardware.camera.password_env"))


def _hw_mission(args: argparse.Namespace) -> Any:
    """The mission with the flag shorthands applied as overrides (validated on load)."""
    from gridbt.mission.loading import load_mission

    sets = [f"{key}={getattr(args, flag)}" for flag, key in _HW_FLAGS
            if getattr(args, flag, None) is not None]
    return load_mission(args.mission, [*sets, *(args.set or [])])


def _calibration(mission: Any) -> tuple[tuple[int, int], str]:
    """The calibrated image size and how to name the calibration in messages."""
    from gridbt.perception.camera import load_camera_model

    model = load_camera_model(mission.calibration)
    name = str(mission.calibration) if mission.calibration else "the built-in lab calibration"
    return tuple(model.resolution), name  # type: ignore[return-value]


def _start_pose(mission: Any) -> Any:
    from gridbt.hw.interfaces import Pose

    x, y = mission.grid.position(mission.start.node)
    return Pose(x, y, float(mission.start.heading or 0.0))


def cmd_hw_check(args: argparse.Namespace) -> int:
    """Open the mission's robot base and camera, print what they report, save one frame;
    or (`--wheels`) turn each wheel alone and compare the reported signs with the command."""
    from gridbt.hw.check import check_hardware
    from gridbt.hw.factory import check_config

    mission = _hw_mission(args)
    size, calib = _calibration(mission)
    if args.wheels:
        check_config(mission.hardware, size, calib)
        return _hw_wheels(args, mission)
    result = check_hardware(mission.hardware, start_pose=_start_pose(mission),
                            camera_resolution=size, calibration_name=calib,
                            frames=args.frames, save=args.save, raw=args.raw)
    if args.json:
        emit_json(result.to_json())
        return EXIT_OK if result.ok else EXIT_FAILED
    _print_base(result.base)
    _print_camera(result.camera)
    if result.ok:
        print("hw check: the robot base and the camera answered")
        return EXIT_OK
    print(f"gridbt: error: hw check failed: {', '.join(result.failed)}", file=sys.stderr)
    return EXIT_FAILED


def _print_base(b: dict[str, Any]) -> None:
    head = f"base       {b['driver']} {b['link']}"
    if "battery_v" not in b:
        print(f"{head}  FAILED: {b.get('error')}")
        return
    if "firmware" in b:
        head += f"  firmware {b['firmware']}"
    if "info" in b:
        head += f" (Info: {b['info']!r})"
    if "controller" in b:
        head += "  controller " + "; ".join(f"{k} {v}" for k, v in b["controller"].items())
    current = f"  current {b['current_a']:.2f} A" if "current_a" in b else ""
    print(f"{head}  battery {b['battery_v']:.2f} V{current}"
          f"  bumper {'PRESSED' if b['bumper'] else 'open'}"
          f"  ({b['frames_ok']} replies, {b['frames_bad']} bad)")
    print("distances  " + " ".join(f"{d:.3f}" for d in b["distances_m"]) + " m"
          "  (sensors 0-8, 40° apart from forward)")
    if "distances_raw" in b:
        print("raw        " + " ".join(f"{d:g}" for d in b["distances_raw"])
              + f"  (/data/distancesensorarray as sent; read as {b['ir_units']})")
    for line in b.get("raw", []):
        print(line)
    if "error" in b:
        print(f"base       FAILED: {b['error']}")


def _print_camera(c: dict[str, Any]) -> None:
    if "frames" in c:
        print(f"camera     {c['driver']} {c['url']}  {c['resolution']} {c['mode']} "
              f"({c['auth']} auth)  {c['frames']} frames: latency median "
              f"{c['latency_median_ms']:.0f} ms, max {c['latency_max_ms']:.0f} ms")
    if "saved" in c:
        print(f"saved      {c['saved']}")
    if "error" in c:
        print(f"camera     {c['driver']} {c['url']}  FAILED: {c['error']}")


def _hw_wheels(args: argparse.Namespace, mission: Any) -> int:
    """Drive each wheel alone (after the operator agrees), report and judge the signs."""
    from gridbt.hw.check import check_wheels

    base = mission.hardware.base
    if not args.yes:
        if not sys.stdin.isatty():
            raise InputError("hw check --wheels moves the robot: run it on a terminal to "
                             "confirm, or pass --yes")
        answer = input(f"Turn each wheel of the robot at {base.link} alone for about a "
                       "second? Lift it or clear the floor; the bumper or any key stops it. "
                       "[y/N] ")
        if answer.strip().lower() not in ("y", "yes"):
            print("hw check --wheels: nothing moved")
            return EXIT_FAILED
    with _AnyKey() as key:
        results = check_wheels(base, _start_pose(mission), should_stop=key.pressed)
    if args.json:
        emit_json({"ok": all(r.ok for r in results) and len(results) == 3,
                   "wheels": [r.to_json() for r in results]})
    else:
        for r in results:
            print(f"wheel {r.wheel}  command {r.command_rpm:+.0f} rpm  velocity "
                  f"{r.velocity_rpm:+.0f} rpm ({'agrees' if r.velocity_agrees else 'DISAGREES'})"
                  f"  position {r.position_change:+.0f} ticks "
                  f"({'agrees' if r.position_agrees else 'DISAGREES'})"
                  f"  other wheels ≤ {r.others_rpm:.0f} rpm"
                  + (f"  stopped by the {r.stopped}" if r.stopped else ""))
    bad = [r for r in results if not r.ok]
    if not bad and len(results) == 3:
        if not args.json:
            print("hw check --wheels: every wheel turns and counts the way it is commanded")
        return EXIT_OK
    why = (f"stopped by the {results[-1].stopped}" if results and results[-1].stopped
           else ", ".join(f"wheel {r.wheel} " + " and ".join(
               w for w, ok in (("velocity", r.velocity_agrees), ("position", r.position_agrees))
               if not ok) + " disagree" + ("s" if r.velocity_agrees != r.position_agrees else "")
               for r in bad))
    print(f"gridbt: error: hw check --wheels: {why}", file=sys.stderr)
    return EXIT_FAILED


class _AnyKey:
    """On a terminal, notices any key pressed (cbreak mode) without blocking."""

    def __enter__(self) -> _AnyKey:
        self._saved: list[Any] | None = None
        self._fd: int | None = None
        if sys.stdin.isatty():
            import termios
            import tty

            self._fd = sys.stdin.fileno()
            self._saved = termios.tcgetattr(self._fd)
            tty.setcbreak(self._fd)
        return self

    def pressed(self) -> bool:
        """True once a key has been pressed."""
        if self._fd is None:
            return False
        import select

        ready, _, _ = select.select([self._fd], [], [], 0)
        return bool(ready)

    def __exit__(self, *exc: object) -> None:
        if self._saved is not None and self._fd is not None:
            import termios

            termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)


def cmd_hw_emulate(args: argparse.Namespace) -> int:
    """Run a base emulator and a camera emulator coupled to the simulator until Ctrl-C."""
    import time

    from gridbt.app.compose import make_simulator
    from gridbt.hw.emulators import EmulatedRobot
    from gridbt.mission.loading import load_mission

    mission = load_mission(args.mission, args.set)
    cam = mission.hardware.camera
    env = args.password_env or getattr(cam, "password_env", None) or "GRIDBT_CAMERA_PASSWORD"
    password = os.environ.get(env) if args.base != "rest" else None
    latency = None if args.latency_ms is None else args.latency_ms / 1000.0
    with EmulatedRobot(make_simulator(mission), base=args.base, user=args.user, password=password,
                       auth=args.auth, latency_s=latency, ir_units=args.ir_units) as robot:
        b = robot.base_section()
        where = b.get("url") or (f"{b['host']}:{b['port']}" if "host" in b else b["port"])
        print(f"base        {args.base} {where}")
        if robot.camera is not None:
            auth = (f"{args.auth.title()} auth, user {args.user}, password from ${env}"
                    if password is not None else f"no auth (set ${env} to require a password)")
            print(f"camera      vapix {robot.camera.url}  ({auth})")
        else:
            print(f"camera      rest {b['url']}/cam0")
        sets = robot.set_flags(mission.hardware)
        pw = f" --set hardware.camera.password_env={env}" if password is not None \
            and env != getattr(cam, "password_env", None) else ""
        print(f"try:        gridbt run {args.mission} {sets}{pw}")
        print(f"            gridbt hw check {args.mission} {sets}{pw}")
        print("Ctrl-C stops the emulators." if args.duration is None
              else f"stopping after {args.duration:g} s.", flush=True)
        end = None if args.duration is None else time.monotonic() + args.duration
        try:
            while end is None or time.monotonic() < end:
                time.sleep(0.05 if end is None else max(0.0, min(0.05, end - time.monotonic())))
        except KeyboardInterrupt:
            pass
        pose = robot.bridge.sim.true_pose()
        served = (len(robot.model.requests) if robot.model is not None
                  else len(robot.rest.drives) if robot.rest is not None else 0)
        frames = robot.camera.frames_served if robot.camera is not None \
            else robot.rest.frames_served if robot.rest is not None else 0
        print(f"served {served} drive requests and {frames} camera frames; robot at "
              f"({pose.x:.0f}, {pose.y:.0f}) mm heading {pose.phi_deg % 360:.1f}°", flush=True)
    return EXIT_OK


def _add_hw(sub: Any) -> None:
    p = sub.add_parser("hw", help="check the real robot, or emulate it on this machine")
    hw = p.add_subparsers(dest="hw_command", required=True, parser_class=_Parser)
    c = hw.add_parser("check", help="read the robot base and time the camera")
    c.add_argument("mission")
    c.add_argument("--port", help="hardware.base.port: serial port (ea09) or TCP port (api1)")
    c.add_argument("--host", help="hardware.base.host (api1)")
    c.add_argument("--url", help="hardware.base.url (rest)")
    c.add_argument("--camera-url", help="hardware.camera.url")
    c.add_argument("--user", help="hardware.camera.user")
    c.add_argument("--password-env", metavar="NAME",
                   help="environment variable with the camera password")
    c.add_argument("--frames", type=_number(1, 1000, integer=True), default=10,
                   help="frames to time, 1-1000 (10)")
    c.add_argument("--save", metavar="FILE.png", default="hw_check.png",
                   help="where to save one frame (hw_check.png)")
    c.add_argument("--raw", action="store_true",
                   help="print one reply with every decoded field beside its offset")
    c.add_argument("--wheels", action="store_true",
                   help="turn each wheel alone for about a second and check the signs")
    c.add_argument("--yes", action="store_true", help="--wheels without asking first")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a mission key")
    c.set_defaults(func=cmd_hw_check)
    e = hw.add_parser("emulate", help="a robot base and camera emulated on the simulator")
    e.add_argument("mission")
    e.add_argument("--base", choices=("ea09", "api1", "rest"), default="ea09",
                   help="ea09: the I/O board on a pty; api1, rest: a robot on 127.0.0.1")
    e.add_argument("--duration", type=_number(0, 86400, "s", lo_open=True), metavar="S",
                   help="stop after S seconds (up to a day)")
    e.add_argument("--auth", choices=("digest", "basic"), default="digest",
                   help="VAPIX camera auth when a password is set (digest)")
    e.add_argument("--user", default="root", help="VAPIX camera user (root)")
    e.add_argument("--password-env", metavar="NAME",
                   help="environment variable with the password the camera will require")
    e.add_argument("--latency-ms", type=_number(0, 10000, "ms"), metavar="MS",
                   help="fixed capture latency, 0-10000 (default: the mission's sim.camera "
                   "figures)")
    e.add_argument("--ir-units", choices=("volts", "metres"), default="volts",
                   help="what the rest emulator's distance sensors report (volts)")
    e.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a mission key")
    e.set_defaults(func=cmd_hw_emulate)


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


#: Floor coordinates and board placements on the command line are within ±FLOOR_MM.
FLOOR_MM = 100_000.0


def _add_calib(sub: Any) -> None:
    p = sub.add_parser("calib", help="camera calibration: project, unproject, fit, synth")
    cs = p.add_subparsers(dest="calib_command", required=True, parser_class=_Parser)
    pr = cs.add_parser("project", help="robot-frame floor point (mm) -> pixel")
    pr.add_argument("calib")
    pr.add_argument("x", type=_number(-FLOOR_MM, FLOOR_MM, "mm"), help="mm forward")
    pr.add_argument("y", type=_number(-FLOOR_MM, FLOOR_MM, "mm"), help="mm left")
    pr.add_argument("--json", action="store_true", help="print one JSON object")
    pr.set_defaults(func=cmd_calib_project)
    un = cs.add_parser("unproject", help="pixel -> robot-frame floor point (mm)")
    un.add_argument("calib")
    un.add_argument("u", type=_number(-1e5, 1e5, "px"),
                    help="pixel column (0 = left), inside the calibration's image")
    un.add_argument("v", type=_number(-1e5, 1e5, "px"),
                    help="pixel row (0 = top), inside the calibration's image")
    un.add_argument("--json", action="store_true", help="print one JSON object")
    un.set_defaults(func=cmd_calib_unproject)
    fi = cs.add_parser("fit", help="fit a calibration file from checkerboard images")
    fi.add_argument("images", nargs="+", metavar="IMAGE")
    fi.add_argument("--board", required=True, metavar="COLSxROWS", help="inner corners, e.g. 9x6")
    fi.add_argument("--square", required=True, type=_number(0, 1000, "mm", lo_open=True),
                    metavar="MM", help="square size, mm")
    fi.add_argument("--origin-mm", nargs=2, type=_number(-FLOOR_MM, FLOOR_MM, "mm"),
                    metavar=("X", "Y"), help="required: where the board's first corner lies, "
                    "seen from the robot centre, mm")
    fi.add_argument("--rotation-deg", type=_number(-360, 360, "deg"), metavar="A",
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
    sy.add_argument("--square", type=_number(0, 1000, "mm", lo_open=True), default=30.0,
                    metavar="MM", help="square size, mm (30)")
    sy.add_argument("--views", type=_number(3, 100, integer=True), default=12, metavar="N",
                    help="hand-held views (12)")
    sy.add_argument("--origin-mm", nargs=2, type=_number(-FLOOR_MM, FLOOR_MM, "mm"),
                    metavar=("X", "Y"), help="where the floor board's corner (0, 0) lies "
                    "(default: the board centred in the view)")
    sy.add_argument("--rotation-deg", type=_number(-360, 360, "deg"), metavar="A",
                    help="the floor board's turn, as for calib fit")
    sy.add_argument("--seed", type=_number(0, 2**31 - 1, integer=True), default=0,
                    help="random poses and noise (0)")
    sy.add_argument("--json", action="store_true", help="print one JSON object")
    sy.set_defaults(func=cmd_calib_synth)


def cmd_vision(args: argparse.Namespace) -> int:
    """Tape detection on one image file."""
    from gridbt.perception.camera import CameraModel
    from gridbt.perception.detector import detect_line, draw_overlay, load_image

    if args.output:
        check_output("-o", args.output, ("png", "jpg", "jpeg", "bmp"))
    image = load_image(args.image)
    camera = CameraModel.load(args.calib) if args.calib else None
    obs = detect_line(image, camera)
    if args.output and not _imwrite(args.output, draw_overlay(image, obs)):
        raise InputError(f"-o {args.output}: cannot write the overlay")
    if args.json:
        emit_json(obs.to_json())
    elif obs.lost:
        print(f"lost: {obs.reason}")
    else:
        pts = "  ".join(f"({u:.1f}, {v:.1f})" for u, v in obs.points_px)
        print(f"line at {pts} px  quality {obs.quality:.2f}")
        if obs.points_mm is not None:
            mm = "  ".join(f"({x:.0f}, {y:.0f})" for x, y in obs.points_mm)
            print(f"floor {mm} mm  heading {obs.heading_deg:+.1f} deg  "
                  f"offset {obs.offset_mm:+.1f} mm")
    if not args.json and obs.crossing_seen:
        d = obs.crossing_distance_mm
        far = "" if d is None else f" {d:.0f} mm ahead"
        print(f"crossing seen{far}")
    return EXIT_OK


def _imwrite(path: str, image: Any) -> bool:
    import cv2

    try:
        return bool(cv2.imwrite(path, image))
    except cv2.error:
        return False


# ----- gridbt ctl -------------------------------------------------------------------------
def cmd_ctl(args: argparse.Namespace) -> int:
    """Pause, resume, quit or ask a running `gridbt run` through its control socket."""
    from gridbt.operator.channel import describe_status, request

    reply = request(args.socket, args.command)
    if args.json:
        emit_json(reply)
    elif not reply.get("ok"):
        print(f"gridbt: ctl: the run refused: {reply.get('error')}", file=sys.stderr)
    elif args.command == "status":
        print(describe_status(reply))
    else:
        print({"pause": "paused", "resume": "resumed", "quit": "quit asked for"}[args.command])
    return EXIT_OK if reply.get("ok") else EXIT_FAILED


def _add_ctl(sub: Any) -> None:
    from gridbt.operator.channel import COMMANDS as CTL_COMMANDS

    p = sub.add_parser("ctl", help="pause, resume, quit or ask a running mission (its socket)")
    p.add_argument("socket", metavar="SOCKET", help="the path `gridbt run` printed at start")
    p.add_argument("command", choices=CTL_COMMANDS)
    p.add_argument("--json", action="store_true", help="print the answer as one JSON object")
    p.set_defaults(func=cmd_ctl)


def _add_vision(sub: Any) -> None:
    p = sub.add_parser("vision", help="detect the tape in an image file (BMP, JPEG, PNG)")
    p.add_argument("image")
    p.add_argument("--calib", metavar="CALIB", help="calibration file: floor points in mm")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("-o", "--output", metavar="OVERLAY.png", help="write an overlay image")
    p.set_defaults(func=cmd_vision)


# ----- gridbt grid import / export ---------------------------------------------------------
def cmd_grid_import(args: argparse.Namespace) -> int:
    """A Nav2 route graph (GeoJSON) to a grid file; prints what was left out."""
    from pathlib import Path

    from gridbt.world.grid import Grid, grid_data
    from gridbt.world.nav2 import grid_yaml, import_graph, read_geojson

    check_output("-o", args.output, ("yaml", "yml"))
    obj = read_geojson(args.geojson)
    named = obj.get("name") if isinstance(obj, dict) else None
    name = named if isinstance(named, str) and named and named != "graph" \
        else Path(args.output).stem
    try:
        data, dropped = import_graph(obj, name)
        grid = Grid.from_data(data)
    except ConfigError as exc:
        raise exc.with_source(args.geojson) from None
    out = grid_data(grid)
    header = [f"Imported from {Path(args.geojson).name} (a Nav2 route graph) by gridbt grid "
              "import.", *(["Left out:"] + [f"  {d}" for d in dropped] if dropped else [])]
    _write_text("-o", args.output, grid_yaml(out, header))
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
    from gridbt.world.grid import Grid
    from gridbt.world.nav2 import export_graph

    check_output("-o", args.output, ("geojson", "json"))
    grid = Grid.load(args.grid)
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


def _add_grid(sub: Any) -> None:
    p = sub.add_parser("grid", help="grid files from and to Nav2 route graphs (GeoJSON)")
    gs = p.add_subparsers(dest="grid_command", required=True, parser_class=_Parser)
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


#: Each entry adds one sub-command to the parser.
COMMANDS: list[Callable[[Any], None]] = [_add_plan, _add_run, _add_ctl, _add_replay, _add_dot,
                                         _add_hw, _add_calib, _add_vision, _add_grid]


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gridbt", description=__doc__)
    parser.add_argument("--version", action="version", version=f"gridbt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add in COMMANDS:
        add(sub)
    return parser


#: Longest error message printed (a value quoted in it is cut before this).
MAX_MESSAGE = 400


def one_line(message: str) -> str:
    """The message on one line of at most MAX_MESSAGE characters."""
    text = " ".join(message.split())
    return text if len(text) <= MAX_MESSAGE else text[:MAX_MESSAGE - 1] + "…"


def main(argv: list[str] | None = None) -> int:
    """Entry point: every gridbt error becomes one line on stderr and an exit code.

    With --json the error is also printed as one object `{"error": "..."}` on stdout
    (unless the command already printed its object).
    """
    global _emitted
    _emitted = False
    argv = sys.argv[1:] if argv is None else list(argv)
    wants_json = "--json" in argv

    def fail(message: str, code: int) -> int:
        message = one_line(message)
        print(f"gridbt: error: {message}", file=sys.stderr)
        if wants_json and not _emitted:
            emit_json({"error": message})
        return code

    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args))
    except InputError as exc:
        return fail(str(exc), EXIT_INPUT)
    except GridbtError as exc:
        return fail(str(exc), EXIT_FAILED)
    except KeyboardInterrupt:
        return fail("interrupted", EXIT_FAILED)
    except BrokenPipeError:
        return EXIT_FAILED
    except Exception as exc:  # noqa: BLE001 - a bug must still end in one clear line
        if os.environ.get("GRIDBT_DEBUG"):
            raise
        return fail(f"internal error: {type(exc).__name__}: {exc} "
                    "(set GRIDBT_DEBUG=1 for the traceback)", EXIT_FAILED)
