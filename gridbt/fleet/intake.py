"""Taking an order or an update (the acceptance steps of §6.6.2, Figure 8 of VDA 5050 2.1)
into the vehicle's record: a new order only when the vehicle is idle and the order starts
where it stands; an update of the same order stitched at the end of the base; a lower
`orderUpdateId` refused (orderUpdateError); the same one again ignored."""

from __future__ import annotations

from gridbt.fleet.messages import ActionRecord, VehicleRecord
from gridbt.fleet.orders import CheckedOrder, HeldOrder, OrderRefusal

#: the errors an accepted order clears (§6.6.4: reported until a new order is accepted)
ORDER_ERRORS = ("validationError", "noRouteError", "orderError", "orderUpdateError",
                "noOrderToCancel")


def _refs(order: CheckedOrder) -> list[tuple[str, str]]:
    return [("orderId", order.order_id), ("orderUpdateId", str(order.update_id))]


def take_order(rec: VehicleRecord, order: CheckedOrder, at_node: str | None) -> str:
    """Take `order` into `rec`: returns "new", "stitched" or "ignored"; raises OrderRefusal.

    `at_node` is the node the robot stands on (None between nodes, after a cancel on an
    edge: then only an order starting at the last node passed is taken)."""
    first = order.nodes[0]
    if order.order_id != rec.order_id or not rec.order_id:
        if rec.busy():
            raise OrderRefusal("orderUpdateError", f"still busy with order {rec.order_id}: a "
                               "new order is taken once it is done or cancelled", _refs(order),
                               v3_type="OTHER_ORDER_ACTIVE")
        here = at_node or rec.last_node_id
        if first.node_id != here:
            raise OrderRefusal("noRouteError", f"the order starts at {first.node_id}, but the "
                               f"robot stands at {here or 'no known node'}",
                               [("nodeId", first.node_id), *_refs(order)],
                               v3_type="START_NODE_OUT_OF_RANGE")
        _start(rec, order)
        return "new"
    if order.update_id < rec.update_id:
        raise OrderRefusal("orderUpdateError", f"orderUpdateId {order.update_id} is lower than "
                           f"the current {rec.update_id}", _refs(order))
    if order.update_id == rec.update_id:
        return "ignored"
    if rec.held is not None and rec.busy():
        rec.held.stitch(order)
        _add_actions(rec, order)
        rec.update_id = order.update_id
        rec.drop_errors(*ORDER_ERRORS)
        return "stitched"
    # the previous base is done (or cancelled): the update continues from the last node
    if (first.node_id, first.sequence_id) != (rec.last_node_id, rec.last_node_seq):
        raise OrderRefusal("orderUpdateError", f"the update starts at {first.node_id} "
                           f"(sequenceId {first.sequence_id}), not at the last node passed "
                           f"{rec.last_node_id} (sequenceId {rec.last_node_seq})", _refs(order))
    if at_node is None or at_node != first.node_id:
        raise OrderRefusal("noRouteError", f"the robot does not stand at {first.node_id}",
                           _refs(order))
    _start(rec, order, keep_actions=True)
    return "stitched"


def _start(rec: VehicleRecord, order: CheckedOrder, keep_actions: bool = False) -> None:
    rec.held = HeldOrder(order.order_id, order.update_id, list(order.nodes), list(order.edges))
    rec.order_id, rec.update_id = order.order_id, order.update_id
    first = order.nodes[0]
    rec.last_node_id, rec.last_node_seq = first.node_id, first.sequence_id
    if not keep_actions:
        rec.actions = [a for a in rec.actions if a.instant]
    rec.drop_errors(*ORDER_ERRORS)
    _add_actions(rec, order)


def _add_actions(rec: VehicleRecord, order: CheckedOrder) -> None:
    """Every action of the order's nodes and edges, WAITING (once each)."""
    have = {a.action_id for a in rec.actions}
    lists = [n.actions for n in order.nodes] + [e.actions for e in order.edges]
    for actions in lists:
        for act in actions:
            if act.action_id not in have:
                rec.actions.append(ActionRecord(act.action_id, act.action_type,
                                                description=act.description))
                have.add(act.action_id)
