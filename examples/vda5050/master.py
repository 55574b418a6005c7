"""A VDA 5050 master control (vda5050-sdk's MasterClient) driving a `gridbt agv` vehicle on
the lab grid (missions/lab_a_to_i.yaml):

1. order `demo`: A→D released with a 1 s HARD `wait` at D, G on the horizon;
2. once the wait is FINISHED, update 1 releases D→G with a NONE `signal` on the edge (a
   half-second pulse on output 1 while the robot drives on); a pause on the way, resume;
3. update 2 releases G→H and the order is cancelled half way along that edge.

    mosquitto -c conf  # or any broker on 127.0.0.1 (README "Fleets (VDA 5050)")
    gridbt agv missions/lab_a_to_i.yaml --serial-number r1 --broker mqtt://127.0.0.1:1883
    python examples/vda5050/master.py --broker mqtt://127.0.0.1:1883 --serial-number r1

Prints what the vehicle reports and exits 0 when every step was seen.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from typing import Any

from vda5050 import Action, BlockingType, MasterClient, MasterConfig, OrderBuilder

MAP = "lab3x3"
#: the lab grid's nodes, m (1 m apart; A at the origin, G north of A)
XY = {"A": (0.0, 0.0), "D": (0.0, 1.0), "G": (0.0, 2.0), "H": (1.0, 2.0)}


def builder(serial: str, update: int, first_seq: int) -> OrderBuilder:
    return OrderBuilder(order_id="demo", manufacturer="gridbt", serial_number=serial,
                        order_update_id=update, start_sequence_id=first_seq)


def node(b: OrderBuilder, name: str, **kw: Any) -> OrderBuilder:
    x, y = XY[name]
    return b.add_node(name, x=x, y=y, map_id=MAP, **kw)


async def wait_state(mc: MasterClient, target: str, pred: Any, what: str,
                     timeout: float = 60.0) -> Any:
    ok = await mc.wait_for(target, lambda s: s.state is not None and pred(s.state),
                           timeout=timeout)
    if not ok:
        raise SystemExit(f"master: timed out waiting for {what}")
    session = await mc.session(target)
    print(f"master: {what}: lastNodeId {session.state.last_node_id}, "
          f"driving {session.state.driving}", flush=True)
    return session.state


def status(state: Any, action_id: str) -> str | None:
    for a in state.action_states:
        if a.action_id == action_id:
            return str(getattr(a.action_status, "value", a.action_status))
    return None


async def run(broker: str, serial: str) -> int:
    target = f"gridbt/{serial}"
    async with MasterClient(MasterConfig(broker_url=broker)) as mc:
        await wait_state(mc, target, lambda s: True, "first state")
        wait = Action(action_id="wait-d", action_type="wait", blocking_type=BlockingType.HARD,
                      action_parameters=[{"key": "seconds", "value": 1.0}])
        b = node(builder(serial, 0, 0), "A")
        b.add_edge("A", "D")
        node(b, "D", actions=[wait])
        b.add_edge("D", "G")
        node(b, "G")
        result = await mc.dispatch(b.horizon_from("G").build(), target)
        print(f"master: order demo/0 dispatched: {result.decision}", flush=True)
        await wait_state(mc, target, lambda s: status(s, "wait-d") == "FINISHED",
                         "wait at D finished")
        b = node(builder(serial, 1, 2), "D")
        beacon = Action(action_id="beacon-dg", action_type="signal",
                        blocking_type=BlockingType.NONE,
                        action_parameters=[{"key": "output", "value": 1},
                                           {"key": "pulse_s", "value": 0.5}])
        b.add_edge("D", "G", actions=[beacon])
        node(b, "G")
        await mc.dispatch(b.build(), target)
        await wait_state(mc, target, lambda s: status(s, "beacon-dg") == "FINISHED"
                         and s.driving, "the edge's signal done while driving")
        await wait_state(mc, target, lambda s: s.last_node_id == "D" and s.driving
                         and (s.distance_since_last_node or 0) > 0.3, "driving D→G")
        await mc.pause(target)
        await wait_state(mc, target, lambda s: s.paused and not s.driving, "paused")
        await asyncio.sleep(1.0)
        await mc.resume(target)
        await wait_state(mc, target, lambda s: s.last_node_id == "G" and not s.node_states
                         and not s.driving, "arrived at G")
        b = node(builder(serial, 2, 4), "G")
        b.add_edge("G", "H")
        node(b, "H")
        await mc.dispatch(b.build(), target)
        await wait_state(mc, target, lambda s: s.last_node_id == "G" and s.driving
                         and (s.distance_since_last_node or 0) > 0.4, "half way G→H")
        await mc.cancel_order(target, action_id="cancel-1")
        state = await wait_state(mc, target, lambda s: status(s, "cancel-1") == "FINISHED",
                                 "cancel finished")
        pos = state.agv_position
        print(f"master: stopped at x {pos.x:.3f} m, y {pos.y:.3f} m, "
              f"{len(state.node_states)} nodes left", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--broker", default="mqtt://127.0.0.1:1883")
    p.add_argument("--serial-number", default="r1")
    args = p.parse_args(argv)
    return asyncio.run(run(args.broker, args.serial_number))


if __name__ == "__main__":
    sys.exit(main())
