"""`gridbt agv` as a process in wall time against mosquitto on 127.0.0.1 (the slow run):
retained ONLINE, a state within 3 s, an order driven with a pause on the way, a cancel in
the middle of an edge (stopped on the tape, order cleared), SIGTERM (OFFLINE, exit 0) and
SIGKILL (the broker sends the last will). Every message is checked against vda5050-sdk's
2.x JSON schemas."""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator
from typing import Any

import pytest

from tests.fleet.fleet_kit import (
    Peer,
    all_valid,
    end_agv,
    instant,
    mosquitto_broker,
    order,
    start_agv,
    terminate_agv,
)

pytestmark = pytest.mark.slow
PREFIX = "uagv/v2/gridbt/r1/"


@pytest.fixture
def broker() -> Iterator[int]:
    with mosquitto_broker() as port:
        yield port


def driving_on(m: dict[str, Any], last: str) -> bool:
    return m["lastNodeId"] == last and m["driving"] and m["distanceSinceLastNode"] > 0.2


def test_agv_pause_cancel_sigterm(broker: int) -> None:
    peer = Peer(broker)
    proc = start_agv(broker)
    try:
        t0 = time.monotonic()
        peer.wait_for("connection", lambda m: m["connectionState"] == "ONLINE", 15)
        first = peer.wait_for("state", lambda m: True, 15)
        assert first["lastNodeId"] == "A"
        online = time.monotonic()
        late = Peer(broker, PREFIX + "connection")
        late.wait_for("connection", lambda m: m["connectionState"] == "ONLINE", 3)
        assert all(r for _, _, r in late.messages)
        late.close()
        # periodic: the next state without any event within the interval (2 s) and a bit
        n = len(peer.of("state"))
        peer.wait_for("state", lambda m: m["headerId"] >= n, 4)
        assert online - t0 < 15
        # A→D→G with a pause on the edge D→G
        peer.send(PREFIX + "order", order("o1", ["A", "D", "G"]))
        peer.wait_for("state", lambda m: driving_on(m, "D"), 30)
        peer.send(PREFIX + "instantActions", instant([("p1", "startPause")]))
        paused = peer.wait_for("state", lambda m: m["paused"], 5)
        t_pause = time.monotonic()
        peer.wait_for("state", lambda m: m["paused"] and not m["driving"], 1.5)
        assert time.monotonic() - t_pause < 1.0
        time.sleep(1.0)
        still = peer.of("state")[-1]
        assert still["lastNodeId"] == "D" and still["paused"] and paused
        peer.send(PREFIX + "instantActions", instant([("p2", "stopPause")]))
        at_g = peer.wait_for("state", lambda m: m["lastNodeId"] == "G" and m["nodeStates"] == []
                             and not m["driving"] and not m["paused"], 30)
        pos = at_g["agvPosition"]
        assert abs(pos["x"]) < 0.05 and abs(pos["y"] - 2.0) < 0.05
        # G→H, cancelled in the middle of the edge: stops there, on the tape
        peer.send(PREFIX + "order", order("o1", ["G", "H"], update=1, first_seq=4))
        peer.wait_for("state", lambda m: driving_on(m, "G") and m["orderUpdateId"] == 1, 30)
        peer.send(PREFIX + "instantActions", instant([("c1", "cancelOrder")]))
        done = peer.wait_for("state", lambda m: any(
            a["actionId"] == "c1" and a["actionStatus"] == "FINISHED"
            for a in m["actionStates"]), 10)
        assert done["nodeStates"] == [] and done["edgeStates"] == [] and not done["driving"]
        assert done["orderId"] == "o1" and done["lastNodeId"] == "G"
        pos = done["agvPosition"]
        assert 0.1 < pos["x"] < 0.95 and abs(pos["y"] - 2.0) < 0.05   # on the tape G–H
        time.sleep(1.0)
        later = peer.of("state")[-1]
        assert abs(later["agvPosition"]["x"] - pos["x"]) < 0.03 and not later["driving"]
        # SIGTERM: OFFLINE, exit 0
        terminate_agv(proc, 15)
        peer.wait_for("connection", lambda m: m["connectionState"] == "OFFLINE", 5)
        all_valid(peer)
    finally:
        end_agv(proc, peer)


@pytest.mark.parametrize("version, prefix, word", [
    ("2.1", PREFIX, "CONNECTIONBROKEN"), ("3.0", "vda5050/v3/gridbt/r1/", "CONNECTION_BROKEN")])
def test_agv_sigkill_last_will(broker: int, version: str, prefix: str, word: str) -> None:
    peer = Peer(broker)
    proc = start_agv(broker, "--vda-version", version)
    try:
        peer.wait_for("connection", lambda m: m["connectionState"] == "ONLINE", 15)
        peer.wait_for("state", lambda m: True, 5)
        proc.send_signal(signal.SIGKILL)
        proc.wait(5)
        will = peer.wait_for("connection", lambda m: m["connectionState"] == word, 10)
        assert will["serialNumber"] == "r1" and will["version"] == f"{version}.0"
        late = Peer(broker, prefix + "connection")
        late.wait_for("connection", lambda m: m["connectionState"] == word, 3)
        late.close()
        if version == "2.1":
            all_valid(peer)
        else:
            from tests.fleet.vda5050_v3 import v3_errors

            all_valid(peer, v3_errors)
    finally:
        end_agv(proc, peer)
