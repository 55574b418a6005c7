"""`gridbt hw check | emulate`: read a robot's sensors once, or stand in for one on loopback."""

from __future__ import annotations

import argparse
import math
import os
import sys
from typing import Any

from gridbt.cli.common import (
    EXIT_FAILED,
    EXIT_OK,
    Parser,
    about_mission,
    emit_json,
    number_arg,
)
from gridbt.errors import InputError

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
    with about_mission(mission):   # a bad hardware section names the file, as elsewhere
        size, calib = _calibration(mission)
        check_config(mission.hardware, size, calib)
        if args.wheels:
            return _hw_wheels(args, mission)
        result = check_hardware(mission.hardware, start_pose=_start_pose(mission),
                                camera_resolution=size, calibration_name=calib,
                                frames=args.frames, save=args.save, raw=args.raw,
                                control_hz=mission.executive.tick_hz)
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
    if "geometry" in b:
        print(f"geometry   {b['geometry']}")
    if "power" in b:
        print("power      " + power_text(b["power"]))
    print("distances  " + " ".join(f"{d:.3f}" for d in b["distances_m"]) + " m"
          "  (sensors 0-8, 40° apart from forward)")
    if "distances_raw" in b:
        print("raw        " + " ".join(f"{d:g}" for d in b["distances_raw"])
              + f"  (/data/distancesensorarray as sent; read as {b['ir_units']})")
    for line in b.get("raw", []):
        print(line)
    if "error" in b:
        print(f"base       FAILED: {b['error']}")


def power_text(p: dict[str, Any]) -> str:
    """'external power no  chargers 2  charger0 idle (state 0) 24.00 V 0.00 A'."""
    ext = {True: "yes", False: "no", None: "not reported"}[p.get("ext_power")]
    n = p.get("num_chargers")
    text = f"external power {ext}  chargers {'not reported' if n is None else n}"
    c = p.get("charger0")
    if c:
        text += f"  charger0 {c.get('state') or '?'} (state {c.get('state_number')})"
        if c.get("battery_v") is not None:
            text += f" {c['battery_v']:.2f} V"
        if c.get("current_a") is not None:
            text += f" {c['current_a']:.2f} A"
    return text


def _print_camera(c: dict[str, Any]) -> None:
    if "frames" in c:
        stream = f" {c['fps']} fps, VAPIX {c['vapix']}" if "fps" in c else ""
        print(f"camera     {c['driver']} {c['url']}  {c['resolution']} {c['mode']}{stream} "
              f"({c['auth']} auth)  {c['frames']} frames: latency median "
              f"{c['latency_median_ms']:.0f} ms, max {c['latency_max_ms']:.0f} ms")
    if "saved" in c:
        print(f"saved      {c['saved']}")
    if "error" in c:
        print(f"camera     {c['driver']} {c['url']}  FAILED: {c['error']}")


def _hw_wheels(args: argparse.Namespace, mission: Any) -> int:
    """Drive each wheel alone (after the operator agrees), report and judge the signs; on
    a REST robot, body motions judged by its odometry."""
    from gridbt.hw.check import check_wheels
    from gridbt.hw.hardware import RestConfig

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
    if isinstance(base, RestConfig):
        return _hw_body_motions(args, mission)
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


def _hw_body_motions(args: argparse.Namespace, mission: Any) -> int:
    """REST: forward, sideways and rotating, judged against the robot's own odometry."""
    from gridbt.hw.bodycheck import check_motions

    with _AnyKey() as key:
        results = check_motions(mission.hardware.base, _start_pose(mission),
                                should_stop=key.pressed)
    ok = len(results) == 3 and all(r.ok for r in results)
    if args.json:
        emit_json({"ok": ok, "motions": [r.to_json() for r in results]})
    else:
        unit = {"rotate": "deg/s"}
        for r in results:
            u = unit.get(r.motion, "mm/s")
            print(f"{r.motion:<9} command {r.command:+.0f} {u}  odometry {r.measured:+.0f} {u}"
                  f" ({r.ratio:.2f})  {r.verdict}"
                  + (f"  stopped by the {r.stopped}" if r.stopped else ""))
    if ok:
        if not args.json:
            print("hw check --wheels: the robot moves the way it is commanded")
        return EXIT_OK
    bad = [r for r in results if not r.ok]
    why = ", ".join(f"{r.motion}: {r.verdict}" for r in bad) or "not every motion ran"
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
                       auth=args.auth, latency_s=latency, ir_units=args.ir_units,
                       board_stop_ms=args.board_stop_ms, board_firmware=args.board_firmware,
                       speed_setting=args.speed_setting,
                       fresh=None if args.keep_pose else (lambda: make_simulator(mission)),
                       on_reset=_say_reset) as robot:
        if robot.rest is not None:
            for slow in args.slow or []:
                robot.rest.slow.update(slow)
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


def _firmware_arg(text: str) -> str:
    """411, 670, 1000 or an EA09 version like 1.4.0 (an argparse type)."""
    from gridbt.hw.emulators.robot import board_version

    try:
        board_version(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _slow_arg(text: str) -> dict[str, float]:
    """'/data/bumper=350' → {'/data/bumper': 0.35} (an argparse type)."""
    path, sep, ms = text.partition("=")
    try:
        value = float(ms)
    except ValueError:
        value = math.nan
    if not sep or not path.startswith("/") or not 0 <= value <= 10000:
        raise argparse.ArgumentTypeError(f"expected PATH=MS like /data/bumper=350 (MS 0-10000), "
                                         f"got {text!r}")
    return {path: value / 1000.0}


def _say_reset(pose: Any) -> None:
    print(f"new client: the robot is back at the mission's start ({pose.x:.0f}, {pose.y:.0f}) "
          f"mm heading {pose.phi_deg % 360:.1f}° (--keep-pose keeps it where it was)",
          flush=True)


def add_hw(sub: Any) -> None:
    p = sub.add_parser("hw", help="check the real robot, or emulate it on this machine")
    hw = p.add_subparsers(dest="hw_command", required=True, parser_class=Parser)
    c = hw.add_parser("check", help="read the robot base and time the camera")
    c.add_argument("mission")
    c.add_argument("--port", help="hardware.base.port: serial port (ea09) or TCP port (api1)")
    c.add_argument("--host", help="hardware.base.host (api1)")
    c.add_argument("--url", help="hardware.base.url (rest)")
    c.add_argument("--camera-url", help="hardware.camera.url")
    c.add_argument("--user", help="hardware.camera.user")
    c.add_argument("--password-env", metavar="NAME",
                   help="environment variable with the camera password")
    c.add_argument("--frames", type=number_arg(1, 1000, integer=True), default=10,
                   help="frames to time, 1-1000 (10)")
    c.add_argument("--save", metavar="FILE.png", default=None,
                   help="save one frame there (nothing is written without it)")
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
    e.add_argument("--duration", type=number_arg(0, 86400, "s", lo_open=True), metavar="S",
                   help="stop after S seconds (up to a day)")
    e.add_argument("--auth", choices=("digest", "basic"), default="digest",
                   help="VAPIX camera auth when a password is set (digest)")
    e.add_argument("--user", default="root", help="VAPIX camera user (root)")
    e.add_argument("--password-env", metavar="NAME",
                   help="environment variable with the password the camera will require")
    e.add_argument("--latency-ms", type=number_arg(0, 10000, "ms"), metavar="MS",
                   help="fixed capture latency, 0-10000 (default: the mission's sim.camera "
                   "figures)")
    e.add_argument("--ir-units", choices=("volts", "metres"), default="volts",
                   help="what the rest emulator's distance sensors report (volts)")
    e.add_argument("--slow", action="append", type=_slow_arg, metavar="PATH=MS",
                   help="rest: answer PATH (e.g. /data/bumper) MS ms late (repeatable)")
    e.add_argument("--speed-setting", choices=("normal", "medium", "slow", "snake"),
                   default="normal", help="rest: the robot's speed setting, which scales every "
                   "command (controld3: 1, 0.75, 0.5, 0.25; normal)")
    e.add_argument("--keep-pose", action="store_true",
                   help="leave the robot where the last run left it for the next client "
                   "(default: put it back at the mission's start)")
    e.add_argument("--board-stop-ms", type=number_arg(1, 10000, "ms"), metavar="MS",
                   help="ea09: stop the motors after MS ms without a request (a board with a "
                   "silence stop; the published firmware has none, the default)")
    e.add_argument("--board-firmware", type=_firmware_arg, default="670", metavar="VERSION",
                   help="ea09, api1: the board's firmware: 411 or 670 (an EA05), 1000 or an "
                   "EA09 version like 1.4.0 written at reply bytes 7-9 (670)")
    e.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a mission key")
    e.set_defaults(func=cmd_hw_emulate)
