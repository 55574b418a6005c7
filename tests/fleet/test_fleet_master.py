"""A third-party master drives gridbt: the example master (vda5050-sdk's MasterClient) sends
an order with a HARD node action, an update with a NONE edge action (run while the robot
drives), a pause and a cancel in the middle of an edge
to a gridbt vehicle in wall time, and sees each step; the robot's ground truth agrees."""

from __future__ import annotations

import asyncio
import importlib.util
import math
import threading

import pytest

from tests.conftest import LAB, ROOT
from tests.fleet.fleet_kit import Peer, all_valid, amqtt_broker

pytest.importorskip("vda5050")
pytest.importorskip("aiomqtt")
pytestmark = pytest.mark.slow

from gridbt.fleet.settings import Vda5050Config  # noqa: E402
from gridbt.fleet.vehicle import Vehicle, VehicleOptions  # noqa: E402
from gridbt.mission.loading import load_mission  # noqa: E402


def load_example():
    spec = importlib.util.spec_from_file_location("vda_master", ROOT / "examples" / "vda5050" /
                                                  "master.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_sdk_master_dispatches_updates_pauses_cancels() -> None:
    master = load_example()
    with amqtt_broker() as port:
        peer = Peer(port)
        cfg = Vda5050Config(broker=f"mqtt://127.0.0.1:{port}", state_interval_s=1.0)
        vehicle = Vehicle(load_mission(LAB), VehicleOptions("r1", cfg, realtime=True))
        vehicle.open()
        stop = threading.Event()
        thread = threading.Thread(target=vehicle.run, args=(stop,), daemon=True)
        thread.start()
        try:
            assert asyncio.run(asyncio.wait_for(
                master.run(f"mqtt://127.0.0.1:{port}", "r1"), 120)) == 0
            robot = vehicle.robot
            assert robot is not None and robot.truth is not None
            pose = robot.truth()
            assert 300 < pose.x < 950 and abs(pose.y - 2000) < 40   # on the tape G–H
            # the edge D→G's NONE signal: output 1 on, then off after its pulse
            log = [(n, on) for _, n, on in robot.context.base._sim.output_log]  # type: ignore[attr-defined]
            assert log == [(1, True), (1, False)]
            states = peer.of("state")
            assert any(s["paused"] for s in states)
            last = states[-1]
            assert last["nodeStates"] == [] and last["orderId"] == "demo"
            # the reported position: the node last passed (G), then odometry from there
            assert math.hypot(last["agvPosition"]["x"] - pose.x / 1000,
                              last["agvPosition"]["y"] - pose.y / 1000) < 0.05
        finally:
            stop.set()
            thread.join(30)
            vehicle.close()
        all_valid(peer)
        peer.close()
