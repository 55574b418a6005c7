"""Order actions as VDA 5050 says (2.1 §6.10.2, §6.12, Figure 17; 3.0 §6.2.2): blockingType
NONE runs beside driving, SOFT beside other actions with the robot standing, HARD alone
with the robot standing; edge actions run while the robot is on their edge (a HARD one
before it enters it) and end at its end; action states WAITING → INITIALIZING → RUNNING
(→ PAUSED) → FINISHED / FAILED; `newBaseRequest` near the end of a base with a horizon.
The simulator in virtual time on an in-process amqtt broker; every message the vehicle
publishes is checked against vda5050-sdk's 2.1 JSON schemas (`running_vehicle`)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import pytest

from tests.fleet.fleet_kit import Run, instant, order, running_vehicle, schema_errors

pytest.importorskip("vda5050")


@pytest.fixture
def run() -> Iterator[Run]:
    with running_vehicle("2.1", schema_errors) as r:
        yield r


def wait(aid: str, blocking: str, seconds: float) -> dict[str, Any]:
    return {"actionId": aid, "actionType": "wait", "blockingType": blocking,
            "actionParameters": [{"key": "seconds", "value": seconds}]}


def status(m: dict[str, Any], aid: str) -> str | None:
    return next((a["actionStatus"] for a in m["actionStates"] if a["actionId"] == aid), None)


def test_blocking_types_at_a_node_and_on_edges(run: Run) -> None:
    # at D: n1 NONE, s1 and s2 SOFT, h1 HARD, n2 NONE (Figure 17: n1, s1, s2 together,
    # then h1 alone, then n2 beside the drive on); DG carries a NONE wait longer than the
    # edge (ended at G), GH a HARD wait run at G before the robot enters the edge
    body = order("o1", ["A", "D", "G", "H"], actions={"D": [
        wait("n1", "NONE", 0.6), wait("s1", "SOFT", 0.3), wait("s2", "SOFT", 0.5),
        wait("h1", "HARD", 0.3), wait("n2", "NONE", 2.0)]})
    body["edges"][1]["actions"] = [wait("e2", "NONE", 600.0)]
    body["edges"][2]["actions"] = [wait("e3", "HARD", 0.3)]
    run.send_order(body)
    done = run.state(lambda m: m["lastNodeId"] == "H" and not m["driving"]
                     and status(m, "e3") == "FINISHED" and status(m, "n2") == "FINISHED",
                     40)
    assert {a["actionId"]: a["actionStatus"] for a in done["actionStates"]} == {
        k: "FINISHED" for k in ("n1", "s1", "s2", "h1", "n2", "e2", "e3")}
    states = [m for m in run.peer.of("state") if m["orderId"] == "o1"]
    st = [{k: status(m, k) for k in ("n1", "s1", "s2", "h1", "n2", "e2", "e3")}
          for m in states]
    # before the node is traversed its actions wait; triggered, they initialise first
    assert st[0]["n1"] == "WAITING" and st[0]["e3"] == "WAITING"
    for k in ("n1", "s1", "h1", "n2", "e3"):
        seen = [s[k] for s in st]
        assert "INITIALIZING" in seen and "RUNNING" in seen, (k, seen)
        assert seen.index("INITIALIZING") < seen.index("RUNNING") < seen.index("FINISHED")
    # parallel: n1, s1 and s2 ran at the same time
    assert any(s["n1"] == s["s1"] == s["s2"] == "RUNNING" for s in st)
    for m, s in zip(states, st, strict=True):
        # HARD runs alone: nothing else runs beside h1; n2 starts only once h1 is done
        if s["h1"] == "RUNNING":
            assert all(s[k] != "RUNNING" for k in ("n1", "s1", "s2", "n2"))
        if s["n2"] in ("RUNNING", "FINISHED"):
            assert s["h1"] == "FINISHED"
        # SOFT and HARD: the robot stands at D while any of them is left
        if any(s[k] in ("INITIALIZING", "RUNNING") for k in ("s1", "s2", "h1")):
            assert not m["driving"] and m["lastNodeId"] == "D"
        # the HARD edge action runs at G, before GH is entered
        if s["e3"] == "RUNNING":
            assert not m["driving"] and m["lastNodeId"] == "G"
            assert [e["edgeId"] for e in m["edgeStates"]] == ["GH"]
        # the edge's NONE action: only while on DG
        if s["e2"] == "RUNNING":
            assert m["lastNodeId"] == "D"
    # NONE: n2 ran while the robot drove on (D→G), and so did the edge's e2
    assert any(s["n2"] == "RUNNING" and m["driving"] for m, s in zip(states, st, strict=True))
    assert any(s["e2"] == "RUNNING" and m["driving"] for m, s in zip(states, st, strict=True))
    # e2 ended at the end of its edge, long before its 600 s
    e2 = next(a for a in done["actionStates"] if a["actionId"] == "e2")
    assert "end of its edge" in e2["resultDescription"]


def test_new_base_request_pause_of_an_action_and_cancel(run: Run) -> None:
    # an action it cannot carry out refuses the order; the action is never reported
    run.send_order(order("o0", ["A", "D"], actions={"D": [wait("bad", "HARD", -1.0)]}))
    bad = run.state(lambda m: any(e["errorType"] == "orderError" for e in m["errors"]))
    assert bad["orderId"] == "" and bad["actionStates"] == []
    # base A–D with a HARD wait at D, G on the horizon
    run.send_order(order("o2", ["A", "D", "G"], released=2,
                         actions={"D": [wait("w", "HARD", 0.8)]}))
    near = run.state(lambda m: m["newBaseRequest"])
    assert near["lastNodeId"] == "A" and near["distanceSinceLastNode"] >= 0.45
    first = [m for m in run.peer.of("state") if m["orderId"] == "o2"][0]
    assert first["newBaseRequest"] is False          # 1 m from the base's end
    run.state(lambda m: status(m, "w") == "RUNNING")
    # paused longer than the wait: its time stands still (2.x's schemas have no PAUSED:
    # it stays RUNNING; 3.0 says PAUSED, tests/fleet/test_fleet_v3.py)
    run.send_instant(instant([("p1", "startPause")]))
    paused = run.state(lambda m: m["paused"])
    assert status(paused, "w") == "RUNNING" and not paused["driving"]
    time.sleep(1.2)
    run.send_instant(instant([("s1", "stateRequest")]))
    still = run.state(lambda m: status(m, "s1") == "FINISHED")
    assert still["paused"] and status(still, "w") == "RUNNING"
    run.send_instant(instant([("p2", "stopPause")]))
    run.state(lambda m: status(m, "w") == "FINISHED" and not m["paused"])
    # the base extended (D→G released, H the horizon): the request is cleared
    run.send_order(order("o2", ["D", "G", "H"], update=1, first_seq=2, released=2))
    cleared = run.state(lambda m: m["orderUpdateId"] == 1)
    assert cleared["newBaseRequest"] is False and cleared["lastNodeId"] == "D"
    again = run.state(lambda m: m["orderUpdateId"] == 1 and m["newBaseRequest"]
                      and m["lastNodeId"] == "D")
    assert again["driving"]
    # all released, no horizon: no request; a long NONE action at H, then a cancel fails it
    run.send_order(order("o2", ["G", "H"], update=2, first_seq=4,
                         actions={"H": [wait("long", "NONE", 600.0)]}))
    at_h = run.state(lambda m: m["lastNodeId"] == "H" and status(m, "long") == "RUNNING")
    assert at_h["newBaseRequest"] is False
    assert not any(m["newBaseRequest"] for m in run.peer.of("state")
                   if m["orderUpdateId"] == 2)
    run.send_instant(instant([("c1", "cancelOrder")]))
    gone = run.state(lambda m: status(m, "c1") == "FINISHED")
    assert status(gone, "long") == "FAILED" and gone["nodeStates"] == []
