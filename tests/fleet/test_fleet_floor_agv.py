"""`gridbt agv --robot r2@B:N --robot r3@C:N`: three vehicles on one simulated floor, in wall
time against mosquitto (slow). Concurrent orders to r1 and r2 both arrive; r1 ordered on
into the node where r2 then stands stops short of it and says why; no robot touches
another (no bumper in any state). Every message valid against vda5050-sdk's 2.x schemas."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.fleet.fleet_kit import (
    Peer,
    all_valid,
    end_agv,
    mosquitto_broker,
    order,
    start_agv,
    terminate_agv,
)

pytestmark = pytest.mark.slow


@pytest.fixture
def broker() -> Iterator[int]:
    with mosquitto_broker() as port:
        yield port


def test_three_robots_one_floor(broker: int) -> None:
    peer = Peer(broker)
    proc = start_agv(broker, "--robot", "r2@B:N", "--robot", "r3@C:N")

    def state_of(serial: str, pred, timeout: float = 40.0) -> dict:
        return peer.wait_for("state", lambda m: m["serialNumber"] == serial and pred(m),
                             timeout)

    try:
        for serial, node in (("r1", "A"), ("r2", "B"), ("r3", "C")):
            state_of(serial, lambda m, node=node: m["lastNodeId"] == node, 30)
        # concurrent orders: r1 A→D→G and r2 B→E→H at the same time
        peer.send("uagv/v2/gridbt/r1/order", order("o1", ["A", "D", "G"], serial="r1"))
        peer.send("uagv/v2/gridbt/r2/order", order("o2", ["B", "E", "H"], serial="r2"))
        done = {s: state_of(s, lambda m, last=last: m["lastNodeId"] == last
                            and m["nodeStates"] == [] and not m["driving"])
                for s, last in (("r1", "G"), ("r2", "H"))}
        assert abs(done["r1"]["agvPosition"]["y"] - 2.0) < 0.05
        assert abs(done["r2"]["agvPosition"]["x"] - 1.0) < 0.05
        # r1 on to H, where r2 stands: it stops short and says why
        peer.send("uagv/v2/gridbt/r1/order", order("o1", ["G", "H", "I"], update=1,
                                                    first_seq=4, serial="r1"))
        why = state_of("r1", lambda m: any(e["errorType"] == "obstacleAhead"
                                           for e in m["errors"]))
        assert why["safetyState"]["fieldViolation"] and why["agvPosition"]["x"] < 0.65
        state_of("r1", lambda m: any(e["errorType"] == "noRouteError" for e in m["errors"]))
        states = peer.of("state")
        assert not any(m["safetyState"]["eStop"] != "NONE" for m in states)
        r2_last = [m for m in states if m["serialNumber"] == "r2"][-1]
        assert abs(r2_last["agvPosition"]["x"] - 1.0) < 0.05   # r2 was not pushed
        r3 = [m for m in states if m["serialNumber"] == "r3"]
        assert r3 and not any(m["driving"] for m in r3)
        terminate_agv(proc)
        for serial in ("r1", "r2", "r3"):
            peer.wait_for("connection", lambda m, s=serial: m["serialNumber"] == s
                          and m["connectionState"] == "OFFLINE", 5)
        all_valid(peer)
    finally:
        end_agv(proc, peer)
