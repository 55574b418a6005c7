"""Two robots on one simulated floor (gridbt.hw.sim.floor): r2 stands at B; r1, ordered
A→B→C through it, sees r2 with its IR sensors, stops short of it without touching it and
says why in its state (fieldViolation, an obstacleAhead warning, then the order fails with
noRouteError: the way stays blocked and the vehicle does not re-plan). Virtual time."""

from __future__ import annotations

import math
import threading
from dataclasses import replace

import pytest

from tests.conftest import LAB
from tests.fleet.fleet_kit import Peer, all_valid, amqtt_broker, order

pytest.importorskip("vda5050")

from gridbt.app.compose import open_robot  # noqa: E402
from gridbt.fleet.settings import Vda5050Config  # noqa: E402
from gridbt.fleet.vehicle import Vehicle, VehicleOptions  # noqa: E402
from gridbt.hw.sim.floor import new_table  # noqa: E402
from gridbt.mission.loading import StartPose, load_mission  # noqa: E402


def test_robot_stops_short_of_the_robot_standing_on_its_route() -> None:
    mission = load_mission(LAB)
    table = new_table(2)
    other = open_robot(replace(mission, start=StartPose("B", 90.0)), floor=(table, 1, 2))
    assert other.truth is not None
    with amqtt_broker() as port:
        peer = Peer(port)
        cfg = Vda5050Config(broker=f"mqtt://127.0.0.1:{port}", state_interval_s=0.5)
        vehicle = Vehicle(mission, VehicleOptions("r1", cfg, realtime=False,
                                                  floor=(table, 0, 2)))
        vehicle.open()
        stop = threading.Event()
        thread = threading.Thread(target=vehicle.run, args=(stop,), daemon=True)
        thread.start()
        try:
            peer.send("uagv/v2/gridbt/r1/order", order("o1", ["A", "B", "C"]))
            seen = peer.wait_for("state", lambda m: any(
                e["errorType"] == "obstacleAhead" for e in m["errors"]), 20)
            assert seen["safetyState"]["fieldViolation"] is True
            assert seen["lastNodeId"] == "A" and seen["agvPosition"]["x"] < 0.7
            failed = peer.wait_for("state", lambda m: any(
                e["errorType"] == "noRouteError" for e in m["errors"]), 20)
            assert failed["nodeStates"] == [] and not failed["driving"]
            states = peer.of("state")
            assert not any(m["safetyState"]["eStop"] != "NONE" for m in states)   # no bumper
            robot = vehicle.robot
            assert robot is not None and robot.truth is not None
            me, them = robot.truth(), other.truth()
            assert math.hypot(them.x - 1000.0, them.y) < 20          # r2 was never pushed
            # the closest r1 came: well short of touching (two bodies of 185 mm radius)
            closest = min(1.0 - m["agvPosition"]["x"] for m in states)
            assert closest > 0.37 + 0.05
            assert math.hypot(me.x - them.x, me.y - them.y) > 370
        finally:
            stop.set()
            thread.join(30)
            vehicle.close()
            other.close()
        all_valid(peer)
        peer.close()
