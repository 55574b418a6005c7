"""gridbt as a VDA 5050 2.1 vehicle on an in-process amqtt broker (127.0.0.1), the
simulator in virtual time (fast): every message the vehicle publishes is checked against
the vda5050-sdk's 2.x JSON schemas; orders, updates, refusals and a node action, judged
by the state messages and by the simulator's ground truth."""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest

from tests.fleet.fleet_kit import Peer, Run, instant, order, running_vehicle, schema_errors

pytest.importorskip("vda5050")



@pytest.fixture
def run() -> Iterator[Run]:
    with running_vehicle("2.1", schema_errors) as r:
        yield r


def truth_mm(run: Run, node: str) -> float:
    robot = run.vehicle.robot
    assert robot is not None and robot.truth is not None
    pose = robot.truth()
    x, y = run.vehicle.mission.grid.position(node)
    return math.hypot(pose.x - x, pose.y - y)


def test_online_retained_then_state_and_headers(run: Run) -> None:
    conn = run.peer.wait_for("connection", lambda m: m["connectionState"] == "ONLINE")
    assert conn["serialNumber"] == "r1" and conn["version"] == "2.1.0"
    # a client that comes later is handed the retained ONLINE at once
    late = Peer(run.peer.port, run.prefix + "connection")
    try:
        late.wait_for("connection", lambda m: m["connectionState"] == "ONLINE", 3.0)
        assert all(r for _, _, r in late.messages)
    finally:
        late.close()
    first = run.state(lambda m: True, 3.0)
    assert first["lastNodeId"] == "A" and first["nodeStates"] == [] and not first["driving"]
    # periodic states (interval 0.5 s), headerId +1 per topic
    run.state(lambda m: m["headerId"] >= 2, 5.0)
    ids = [m["headerId"] for m in run.peer.of("state")]
    assert ids == list(range(len(ids)))
    assert run.peer.of("visualization")


def test_order_a_d_g_driven_then_update_stitched(run: Run) -> None:
    # A→D released, G on the horizon: the robot drives to D and waits there
    run.send_order(order("o1", ["A", "D", "G"], released=2))
    at_d = run.state(lambda m: m["orderId"] == "o1" and m["lastNodeId"] == "D"
                     and not m["driving"])
    assert [n["nodeId"] for n in at_d["nodeStates"]] == ["G"]
    assert at_d["nodeStates"][0]["released"] is False
    # update 1 releases D→G: stitched at D (sequenceId 2), driven
    run.send_order(order("o1", ["D", "G"], update=1, first_seq=2))
    at_g = run.state(lambda m: m["orderUpdateId"] == 1 and m["lastNodeId"] == "G"
                     and m["nodeStates"] == [] and not m["driving"])
    assert at_g["lastNodeSequenceId"] == 4 and at_g["edgeStates"] == []
    pos = at_g["agvPosition"]
    assert math.hypot(pos["x"] - 0.0, pos["y"] - 2.0) < 0.05
    assert truth_mm(run, "G") < 50.0
    # the order is done: update 2 continues from G (sequenceId 4) to H and I
    run.send_order(order("o1", ["G", "H", "I"], update=2, first_seq=4))
    at_i = run.state(lambda m: m["orderUpdateId"] == 2 and m["lastNodeId"] == "I"
                     and m["nodeStates"] == [] and not m["driving"])
    assert at_i["lastNodeSequenceId"] == 8 and truth_mm(run, "I") < 50.0
    # a lower orderUpdateId is refused, the order kept
    run.send_order(order("o1", ["I"], update=1, first_seq=8))
    bad = run.state(lambda m: any(e["errorType"] == "orderUpdateError" for e in m["errors"]))
    assert bad["orderUpdateId"] == 2 and bad["lastNodeId"] == "I"
    # the states on the way: driving on an edge at some point, D passed before G
    seen = [(m["lastNodeId"], m["driving"]) for m in run.peer.of("state")]
    assert ("A", True) in seen and ("D", True) in seen


def test_missing_edge_refused_and_nothing_moves(run: Run) -> None:
    run.state(lambda m: True, 3.0)
    run.send_order(order("o2", ["A", "E"], positions=False))   # no diagonal edge
    bad = run.state(lambda m: any(e["errorType"] == "noRouteError" for e in m["errors"]))
    err = next(e for e in bad["errors"] if e["errorType"] == "noRouteError")
    assert {"referenceKey": "edgeId", "referenceValue": "AE"} in err["errorReferences"]
    assert bad["orderId"] == "" and bad["nodeStates"] == []
    run.state(lambda m: m["headerId"] >= bad["headerId"] + 2, 5.0)
    assert not any(m["driving"] for m in run.peer.of("state"))
    assert truth_mm(run, "A") < 20.0


def test_bad_position_and_unknown_action_are_validation_errors(run: Run) -> None:
    body = order("o3", ["A", "D"])
    body["nodes"][1]["nodePosition"]["x"] = 0.3
    run.send_order(body)
    run.state(lambda m: any(e["errorType"] == "validationError" and "0.30 m" in
                            e.get("errorDescription", "") for e in m["errors"]))
    run.send_order(order("o4", ["A", "D"], actions={"D": [
        {"actionId": "x1", "actionType": "pick", "blockingType": "HARD"}]}))
    bad = run.state(lambda m: any("pick" in e.get("errorDescription", "") for e in m["errors"]))
    assert bad["orderId"] == "" and not bad["driving"]
    edge_action = order("o6", ["A", "D"])
    edge_action["edges"][0]["actions"] = [{"actionId": "e1", "actionType": "lift",
                                           "blockingType": "NONE"}]
    run.send_order(edge_action)
    bad = run.state(lambda m: any("lift" in e.get("errorDescription", "") for e in m["errors"]))
    assert bad["orderId"] == "" and bad["actionStates"] == []
    single = order("o7", ["A", "D"], actions={"D": [{"actionId": "s1", "actionType": "wait",
                                                     "blockingType": "SINGLE"}]})
    run.send_order(single)       # SINGLE is 3.0's; this vehicle speaks 2.1
    bad = run.state(lambda m: any("'SINGLE'" in e.get("errorDescription", "")
                                  for e in m["errors"]))
    assert bad["orderId"] == "" and bad["actionStates"] == []


def test_hard_wait_at_node_finished_while_standing(run: Run) -> None:
    wait = {"actionId": "w1", "actionType": "wait", "blockingType": "HARD",
            "actionParameters": [{"key": "seconds", "value": 2.0}]}
    run.send_order(order("o5", ["A", "D"], actions={"D": [wait]}))
    running = run.state(lambda m: any(a["actionId"] == "w1" and a["actionStatus"] == "RUNNING"
                                      for a in m["actionStates"]))
    assert running["lastNodeId"] == "D" and not running["driving"]
    done = run.state(lambda m: any(a["actionId"] == "w1" and a["actionStatus"] == "FINISHED"
                                   for a in m["actionStates"]))
    assert done["lastNodeId"] == "D" and not done["driving"]
    # between RUNNING and FINISHED the robot stood at D
    between = [m for m in run.peer.of("state")
               if running["headerId"] <= m["headerId"] <= done["headerId"]]
    assert not any(m["driving"] for m in between)
    assert truth_mm(run, "D") < 50.0


def test_cancel_without_order_and_requests(run: Run) -> None:
    run.send_instant(instant([("c1", "cancelOrder"), ("f1", "factsheetRequest"),
                              ("s1", "stateRequest"), ("z1", "dance")]))
    st = run.state(lambda m: any(a["actionId"] == "c1" for a in m["actionStates"]))
    status = {a["actionId"]: a["actionStatus"] for a in st["actionStates"]}
    assert status == {"c1": "FAILED", "f1": "FINISHED", "s1": "FINISHED", "z1": "FAILED"}
    assert any(e["errorType"] == "noOrderToCancel" and e["errorLevel"] == "WARNING"
               for e in st["errors"])
    fs = run.peer.wait_for("factsheet", lambda m: True)
    assert fs["typeSpecification"]["agvKinematic"] == "OMNI"
    kinds = {a["actionType"] for a in fs["protocolFeatures"]["agvActions"]}
    assert {"wait", "cancelOrder", "startPause"} <= kinds
    wait = next(a for a in fs["protocolFeatures"]["agvActions"] if a["actionType"] == "wait")
    assert wait["actionScopes"] == ["NODE", "EDGE"]
