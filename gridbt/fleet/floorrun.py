"""Several vehicles on one simulated floor (`gridbt agv --robot ID@NODE:HEADING ...`): one
process per robot (each runs its own behaviour tree, whose blackboard is per process),
all on one shared pose table (`gridbt.hw.sim.floor`), each its own VDA 5050 vehicle with
its own serial number. SIGTERM or SIGINT to the parent stops every robot (OFFLINE each)."""

from __future__ import annotations

import multiprocessing
import signal
import sys
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from gridbt.config import schema
from gridbt.config.yamlfile import read_yaml
from gridbt.errors import ConfigError, GridbtError, InputError
from gridbt.fleet.settings import Vda5050Config
from gridbt.mission.loading import (
    Mission,
    StartPose,
    apply_overrides,
    mission_from_data,
    parse_heading,
)


def load_vehicle_mission(path: str, overrides: list[str] | None) -> Mission:
    """The mission, its goal and stops optional (a vehicle goes where orders send it)."""
    data = read_yaml(Path(path))
    try:
        if not isinstance(data, dict):
            raise ConfigError("", f"a mission must be a mapping at the top level, got "
                              f"{schema.describe(data)}")
        data = apply_overrides(data, overrides)
        if "goal" not in data and not data.get("stops") and isinstance(data.get("start"), dict):
            data["goal"] = {"node": data["start"].get("node")}
        return mission_from_data(data, Path(path))
    except ConfigError as exc:
        raise exc.with_source(str(path)) from None


@dataclass(frozen=True)
class Seat:
    """One robot of the floor: its serial number and where it starts."""

    serial: str
    node: str
    heading: float


def parse_seat(text: str, mission: Mission) -> Seat:
    """`r2@B:N` -> Seat('r2', 'B', 90.0); the node must be one of the grid's."""
    serial, at, rest = text.partition("@")
    node, colon, heading = rest.partition(":")
    if not serial or not at or not node or not colon or not heading:
        raise InputError(f"--robot: expected ID@NODE:HEADING (e.g. r2@B:N), got {text!r}")
    if node not in mission.grid:
        raise InputError(f"--robot {text}: {node!r} is not a node of grid {mission.grid.name} "
                         f"(nodes: {mission.grid.describe_nodes()})")
    try:
        deg = parse_heading(heading, "--robot")
    except ConfigError as exc:
        raise InputError(f"--robot {text}: {exc}") from None
    return Seat(serial, node, deg)


def check_seats(seats: list[Seat]) -> None:
    serials = [s.serial for s in seats]
    nodes = [s.node for s in seats]
    for word, items in (("serial number", serials), ("start node", nodes)):
        twice = sorted({x for x in items if items.count(x) > 1})
        if twice:
            raise InputError(f"--robot: two robots with the {word} {', '.join(twice)}")


def serve_one(path: str, overrides: list[str] | None, cfg: Vda5050Config, seat: Seat,
              table: Any, slot: int, count: int) -> None:
    """A child process: robot `slot` as a vehicle until SIGTERM (exit 0), or a one-line
    error (exit 2 bad input, 1 otherwise)."""
    from gridbt.fleet.vehicle import Vehicle, VehicleOptions

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda s, f: stop.set())
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the parent turns Ctrl-C into SIGTERM
    try:
        mission = replace(load_vehicle_mission(path, overrides),
                          start=StartPose(seat.node, seat.heading))
        vehicle = Vehicle(mission, VehicleOptions(seat.serial, cfg, realtime=True,
                                                  floor=(table, slot, count)))
        try:
            vehicle.open()
            print(f"gridbt: vehicle {vehicle.ident.topic('')[:-1]} at {seat.node}",
                  file=sys.stderr, flush=True)
            vehicle.run(stop)
        finally:
            vehicle.close()
    except GridbtError as exc:
        print(f"gridbt: error: {seat.serial}: {exc}", file=sys.stderr, flush=True)
        sys.exit(2 if isinstance(exc, InputError) else 1)


def serve_floor(path: str, overrides: list[str] | None, cfg: Vda5050Config,
                seats: list[Seat]) -> int:
    """Run every seat in its own process until SIGTERM/SIGINT or until one of them ends
    (then the others are stopped too); 0 when all ended cleanly."""
    from gridbt.hw.sim.floor import new_table

    ctx = multiprocessing.get_context("spawn")
    table = new_table(len(seats), ctx)
    procs = [ctx.Process(target=serve_one, name=f"gridbt-agv-{s.serial}",
                         args=(path, overrides, cfg, s, table, i, len(seats)))
             for i, s in enumerate(seats)]
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda s, f: stop.set())
                for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        for p in procs:
            p.start()
        while not stop.is_set() and all(p.is_alive() for p in procs):
            time.sleep(0.1)
    finally:
        for p in procs:
            if p.is_alive() and p.pid is not None:
                p.terminate()          # SIGTERM: OFFLINE, robot stopped
        for p in procs:
            p.join(15)
            if p.is_alive():
                p.kill()
                p.join(5)
        for sig, old in previous.items():
            signal.signal(sig, old)
    codes = [p.exitcode for p in procs]
    return 0 if all(c == 0 for c in codes) else max(abs(c or 1) for c in codes if c != 0)
