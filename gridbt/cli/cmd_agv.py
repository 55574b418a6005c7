"""`gridbt agv`: run the mission's robot as a VDA 5050 vehicle over MQTT until SIGTERM or
SIGINT (exit 0 after OFFLINE)."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from dataclasses import replace
from types import FrameType
from typing import Any

from gridbt.cli.common import EXIT_OK, about_mission
from gridbt.errors import InputError


def cmd_agv(args: argparse.Namespace) -> int:
    from gridbt.fleet.floorrun import (
        Seat,
        check_seats,
        load_vehicle_mission,
        parse_seat,
        serve_floor,
    )
    from gridbt.fleet.settings import VERSIONS
    from gridbt.fleet.topics import parse_broker
    from gridbt.fleet.vehicle import Vehicle, VehicleOptions

    mission = load_vehicle_mission(args.mission, args.set)
    cfg = mission.vda5050
    changes: dict[str, Any] = {}
    if args.broker:
        changes["broker"] = args.broker
    if args.manufacturer:
        changes["manufacturer"] = args.manufacturer
    if args.vda_version:
        if args.vda_version not in VERSIONS:
            raise InputError(f"--vda-version: {args.vda_version!r} is not one of "
                             f"{', '.join(VERSIONS)}")
        changes["version"] = args.vda_version
    cfg = replace(cfg, **changes)
    parse_broker(cfg.broker)
    serial = args.serial_number or cfg.serial_number or "r1"
    if args.robot:
        if mission.robot != "sim":
            raise InputError("--robot puts several robots on one simulated floor: it needs "
                             "`robot: sim`")
        seats = [Seat(serial, mission.start.node, mission.start_heading)]
        seats += [parse_seat(text, mission) for text in args.robot]
        check_seats(seats)
        return serve_floor(args.mission, args.set, cfg, seats)
    stop = threading.Event()

    def handler(signum: int, frame: FrameType | None) -> None:
        stop.set()

    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, handler)
    with about_mission(mission):
        vehicle = Vehicle(mission, VehicleOptions(serial, cfg, realtime=True))
        try:
            vehicle.open()
            print(f"gridbt: vehicle {vehicle.ident.topic('')[:-1]} on {cfg.broker} "
                  f"(VDA 5050 {cfg.version}); stop with Ctrl-C or kill -TERM", file=sys.stderr,
                  flush=True)
            vehicle.run(stop)
        finally:
            vehicle.close()
    return EXIT_OK


def add_agv(sub: Any) -> None:
    p = sub.add_parser("agv", help="run the robot as a VDA 5050 vehicle (MQTT)")
    p.add_argument("mission")
    p.add_argument("--broker", metavar="mqtt://HOST:PORT",
                   help="MQTT broker (default: vda5050.broker, mqtt://127.0.0.1:1883)")
    p.add_argument("--manufacturer", help="manufacturer in topics (default: gridbt)")
    p.add_argument("--serial-number", help="serial number in topics (default: r1)")
    p.add_argument("--vda-version", metavar="2.0|2.1|3.0",
                   help="protocol version (default: vda5050.version, 2.1)")
    p.add_argument("--robot", action="append", metavar="ID@NODE:HEADING",
                   help="one more robot on the same simulated floor, its own vehicle "
                        "(repeatable; e.g. r2@B:N)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a mission key")
    p.set_defaults(func=cmd_agv)
