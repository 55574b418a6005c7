"""Two robots on one simulated floor (`gridbt agv --robot r2@C:N`, wall time, mosquitto)
driven by a third-party master, vda5050-sdk's MasterClient, doing the traffic itself:

1. crossing: r1 A→D→E→F and r2 C→B with E, H on its horizon; r2 asks for more at B
   (`newBaseRequest`), the master extends its base through E only once r1 has left E;
2. following: r2 H→G, and r1 F→I→H behind it on the same line once r2 is under way;
3. r1 ordered on through G, where r2 stands: it stops short and says why (an
   `obstacleAhead` warning, `fieldViolation`, then the order fails with `noRouteError`).

Every order arrives where it should; no robot ever touches the other (no bumper event in
any state); every message is valid against the sdk's 2.x JSON schemas (slow)."""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from typing import Any

import pytest

from tests.fleet.fleet_kit import (
    POS,
    Peer,
    all_valid,
    end_agv,
    mosquitto_broker,
    start_agv,
    terminate_agv,
)

vda5050 = pytest.importorskip("vda5050")
pytest.importorskip("aiomqtt")
pytestmark = pytest.mark.slow

R1, R2 = "gridbt/r1", "gridbt/r2"


@pytest.fixture
def broker() -> Iterator[int]:
    with mosquitto_broker() as port:
        yield port


def build(serial: str, order_id: str, nodes: list[str], update: int = 0, first_seq: int = 0,
          horizon: str | None = None) -> Any:
    """An order over the lab grid by the sdk's OrderBuilder (positions from the grid)."""
    b = vda5050.OrderBuilder(order_id=order_id, manufacturer="gridbt", serial_number=serial,
                             order_update_id=update, start_sequence_id=first_seq)
    for i, n in enumerate(nodes):
        if i:
            b.add_edge(nodes[i - 1], n)
        # the master's acceptance takes a first node within allowedDeviationXY of the
        # robot (the reported position: the node plus odometry since, a few mm)
        b.add_node(n, x=POS[n][0], y=POS[n][1], map_id="lab3x3", allowed_deviation_xy=0.05)
    if horizon is not None:
        b.horizon_from(horizon)
    return b.build()


async def until(mc: Any, target: str, pred: Any, what: str, timeout: float = 60.0) -> Any:
    ok = await mc.wait_for(target, lambda s: s.state is not None and pred(s.state),
                           timeout=timeout)
    state = (await mc.session(target)).state
    assert ok, (f"master: no {what} from {target} in {timeout} s; its last state: "
                f"{state.model_dump(exclude_none=True) if state is not None else None}")
    return state


def arrived(node: str) -> Any:
    return lambda s: s.last_node_id == node and not s.node_states and not s.driving


async def send(mc: Any, order: Any, target: str) -> None:
    """Dispatch through the sdk's acceptance checks (Figure 8 on the master's side)."""
    result = await mc.dispatch(order, target)
    assert result.accepted, (order.order_id, order.order_update_id, result)


async def master(url: str) -> dict[str, Any]:
    seen: dict[str, Any] = {}
    async with vda5050.MasterClient(vda5050.MasterConfig(broker_url=url)) as mc:
        await until(mc, R1, lambda s: s.last_node_id == "A", "first state")
        await until(mc, R2, lambda s: s.last_node_id == "C", "first state")
        # 1. crossing at E: r1 through first; r2 waits at B for its base to be extended
        await send(mc, build("r1", "x1", ["A", "D", "E", "F"]), R1)
        await send(mc, build("r2", "x2", ["C", "B", "E", "H"], horizon="E"), R2)
        assert await mc.wait_for_base_request(R2, timeout=60)
        seen["r2 asks"] = (await mc.session(R2)).state
        await until(mc, R1, lambda s: s.last_node_id == "F", "r1 past E")
        seen["r2 before"] = (await mc.session(R2)).state
        await send(mc, build("r2", "x2", ["B", "E", "H"], update=1, first_seq=2), R2)
        mc.clear_base_request(R2)
        seen["r1 at F"] = await until(mc, R1, arrived("F"), "r1 at F")
        seen["r2 at H"] = await until(mc, R2, arrived("H"), "r2 at H")
        # 2. following: r2 H→G, r1 F→I→H behind it once r2 is on its way
        await send(mc, build("r2", "y2", ["H", "G"]), R2)
        await until(mc, R2, lambda s: s.driving and (s.distance_since_last_node or 0) > 0.2,
                    "r2 under way")
        await send(mc, build("r1", "y1", ["F", "I", "H"]), R1)
        seen["r2 at G"] = await until(mc, R2, arrived("G"), "r2 at G")
        seen["r1 at H"] = await until(mc, R1, arrived("H"), "r1 at H")
        # 3. r1 through G, where r2 stands
        await send(mc, build("r1", "z1", ["H", "G", "D"]), R1)
        seen["why"] = await until(mc, R1, lambda s: any(
            e.error_type == "obstacleAhead" for e in s.errors), "the obstacle")
        seen["failed"] = await until(mc, R1, lambda s: any(
            e.error_type == "noRouteError" for e in s.errors) and not s.driving, "the failure")
    return seen


def test_master_crossing_following_and_blocked(broker: int) -> None:
    peer = Peer(broker)
    proc = start_agv(broker, "--robot", "r2@C:N")
    try:
        seen = asyncio.run(asyncio.wait_for(master(f"mqtt://127.0.0.1:{broker}"), 400))
        # crossing: r2 asked at (or just before) B, and stood at B until r1 had left E
        asks = seen["r2 asks"]
        assert asks.new_base_request and asks.order_id == "x2"
        assert seen["r2 before"].last_node_id == "B"
        for key, (x, y) in (("r1 at F", POS["F"]), ("r2 at H", POS["H"]),
                            ("r2 at G", POS["G"]), ("r1 at H", POS["H"])):
            pos = seen[key].agv_position
            assert abs(pos.x - x) < 0.05 and abs(pos.y - y) < 0.05, (key, pos)
        assert not seen["r1 at F"].new_base_request and not seen["r2 at H"].new_base_request
        # blocked: stopped short of r2 at G, and said why
        why = seen["why"]
        assert why.safety_state.field_violation and why.last_node_id == "H"
        states = peer.of("state")
        r1_z = [m for m in states if m["serialNumber"] == "r1" and m["orderId"] == "z1"]
        assert min(m["agvPosition"]["x"] for m in r1_z) > 0.37 + 0.05
        # never a contact, r2 never pushed off G
        assert not any(m["safetyState"]["eStop"] != "NONE" for m in states)
        assert not any(e["errorType"] == "collision" for m in states for e in m["errors"])
        r2_last = [m for m in states if m["serialNumber"] == "r2"][-1]
        assert abs(r2_last["agvPosition"]["x"]) < 0.05 and r2_last["lastNodeId"] == "G"
        terminate_agv(proc)
        all_valid(peer)
    finally:
        end_agv(proc, peer)
