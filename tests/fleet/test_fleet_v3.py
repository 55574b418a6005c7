"""gridbt as a VDA 5050 3.0 vehicle (`vda5050/v3/...`) on an in-process amqtt broker, the
simulator in virtual time: every message judged by the 3.0 models written from the
standard's text (tests/fleet/vda5050_v3.py); the 3.0 names (CONNECTION_BROKEN, powerSupply,
mobileRobotPosition, instantActionStates, UPPER_SNAKE error types)."""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest

from tests.fleet.fleet_kit import Run, instant, order, running_vehicle

pytest.importorskip("pydantic")
from tests.fleet.vda5050_v3 import v3_errors  # noqa: E402


def v3(body: dict) -> dict:
    body["version"] = "3.0.0"
    return body


@pytest.fixture
def run() -> Iterator[Run]:
    with running_vehicle("3.0", v3_errors) as r:
        yield r


def test_v3_topics_connection_and_state_fields(run: Run) -> None:
    conn = run.peer.wait_for("connection", lambda m: m["connectionState"] == "ONLINE")
    assert conn["version"] == "3.0.0"
    assert all(t.startswith("vda5050/v3/gridbt/r1/") for t, _, _ in run.peer.messages)
    st = run.state(lambda m: True, 3.0)
    assert "powerSupply" in st and "batteryState" not in st
    assert st["mobileRobotPosition"]["localized"] is True and "agvPosition" not in st
    assert st["instantActionStates"] == [] and st["safetyState"]["activeEmergencyStop"] == "NONE"
    vis = run.peer.wait_for("visualization", lambda m: True, 3.0)
    assert vis["referenceStateHeaderId"] <= run.peer.of("state")[-1]["headerId"]


def test_v3_order_wait_refusals_and_instant_states(run: Run) -> None:
    wait = {"actionId": "w1", "actionType": "wait", "blockingType": "HARD",
            "actionParameters": [{"key": "seconds", "value": 1.0}]}
    body = v3(order("o1", ["A", "D"], actions={"D": [wait]}))
    body["edges"][0]["maximumSpeed"] = 0.2
    run.send_order(body)
    done = run.state(lambda m: m["lastNodeId"] == "D" and any(
        a["actionId"] == "w1" and a["actionStatus"] == "FINISHED" for a in m["actionStates"]))
    assert done["nodeStates"] == [] and not done["driving"]
    pos = done["mobileRobotPosition"]
    assert math.hypot(pos["x"], pos["y"] - 1.0) < 0.05
    run.send_order(v3(order("o1", ["D", "G"], update=3, first_seq=2)))
    run.send_order(v3(order("o1", ["G"], update=1, first_seq=4)))
    run.state(lambda m: any(e["errorType"] == "OUTDATED_ORDER_UPDATE" for e in m["errors"]))
    run.state(lambda m: m["orderUpdateId"] == 3 and m["lastNodeId"] == "G" and not m["driving"])
    run.send_order(v3(order("o2", ["G", "E"], positions=False)))
    run.state(lambda m: any(e["errorType"] == "NO_ROUTE_TO_TARGET" for e in m["errors"]))
    run.send_instant(v3(instant([("c1", "cancelOrder"), ("s1", "stateRequest")])))
    st = run.state(lambda m: any(a["actionId"] == "c1" for a in m["instantActionStates"]))
    assert not any(a["actionId"] == "c1" for a in st["actionStates"])
    assert any(e["errorType"] == "NO_ORDER_TO_CANCEL" for e in st["errors"])
    run.send_instant(v3(instant([("f1", "factsheetRequest")])))
    fs = run.peer.wait_for("factsheet", lambda m: True)
    assert fs["typeSpecification"]["mobileRobotKinematics"] == "OMNIDIRECTIONAL"


def test_v3_edge_action_and_paused_action(run: Run) -> None:
    def status(m: dict, aid: str) -> str | None:
        return next((a["actionStatus"] for a in m["actionStates"] if a["actionId"] == aid),
                    None)

    hard = {"actionId": "w1", "actionType": "wait", "blockingType": "HARD",
            "actionParameters": [{"key": "seconds", "value": 0.8}]}
    single = {"actionId": "e1", "actionType": "wait", "blockingType": "SINGLE",
              "actionParameters": [{"key": "seconds", "value": 600.0}]}
    body = v3(order("o1", ["A", "D"], actions={"D": [hard]}))
    body["edges"][0]["actions"] = [single]
    run.send_order(body)
    # SINGLE on the edge: runs while the robot drives it, ended at D (FINISHED)
    on_edge = run.state(lambda m: status(m, "e1") == "RUNNING" and m["driving"])
    assert on_edge["lastNodeId"] == "A"
    run.state(lambda m: status(m, "w1") == "RUNNING")
    run.send_instant(v3(instant([("p1", "startPause")])))
    paused = run.state(lambda m: status(m, "w1") == "PAUSED")
    assert paused["paused"] and not paused["driving"] and paused["lastNodeId"] == "D"
    assert status(paused, "e1") == "FINISHED"
    run.send_instant(v3(instant([("p2", "stopPause")])))
    done = run.state(lambda m: status(m, "w1") == "FINISHED")
    assert not done["paused"]
    assert any(a["actionId"] == "p1" and a["actionStatus"] == "FINISHED"
               for a in done["instantActionStates"])
