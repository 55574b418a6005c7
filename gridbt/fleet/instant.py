"""Instant actions (§6.8 of VDA 5050) on a line-guided robot:

- `startPause` / `stopPause`: gridbt's pause (the tree holds the robot where it is, on an
  edge or at a node, and resumes from there);
- `cancelOrder`: the robot stops at once, on the tape; scheduled and running order actions
  FAILED, the order's nodes and edges cleared (orderId kept), the cancel FINISHED once the
  robot stands; with no order it FAILS with a `noOrderToCancel` warning;
- `stateRequest`, `factsheetRequest`: publish one now;
- `initPosition`: the robot stands at node `lastNodeId` (its x, y, theta), for the next order.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

from gridbt.bt.context import Operator
from gridbt.fleet.messages import ActionRecord, VehicleRecord
from gridbt.fleet.settings import INSTANT_ACTIONS as SUPPORTED
from gridbt.mission.loading import Mission


class Vehicle(Protocol):
    """What instant actions need of the vehicle (`gridbt.fleet.vehicle.Vehicle`)."""

    rec: VehicleRecord
    operator: Operator
    mission: Mission
    ex: Any
    at_node: str | None
    heading: float

    def error(self, error_type: str, level: str, text: str,
              references: list[tuple[str, str]] | None = None) -> None: ...

    def changed(self) -> None: ...

    def publish_factsheet(self) -> None: ...

    def request_cancel(self, action_id: str) -> bool: ...

    def anchor(self, node: str) -> None: ...

    def abort_actions(self) -> None: ...


class InstantActions:
    """Carries out the instant actions of one vehicle (in its own thread)."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.v = vehicle

    def take(self, msg: dict[str, Any]) -> None:
        actions = msg.get("actions", msg.get("instantActions"))
        if not isinstance(actions, list):
            self.v.error("validationError", "WARNING", "instantActions: no actions array")
            return
        for raw in actions:
            if not isinstance(raw, dict) or not isinstance(raw.get("actionId"), str) \
                    or not isinstance(raw.get("actionType"), str):
                self.v.error("validationError", "WARNING",
                             "instantActions: each action needs actionId and actionType")
                continue
            self._one(raw)
        self.v.changed()

    def _record(self, raw: dict[str, Any]) -> ActionRecord:
        rec = self.v.rec
        rec.actions = [a for a in rec.actions if a.action_id != raw["actionId"]]
        a = ActionRecord(raw["actionId"], raw["actionType"], instant=True)
        rec.actions.append(a)
        return a

    def _one(self, raw: dict[str, Any]) -> None:
        v = self.v
        kind = raw["actionType"]
        a = self._record(raw)
        params: dict[str, Any] = {str(p.get("key")): p.get("value")
                                  for p in raw.get("actionParameters") or []
                                  if isinstance(p, dict)}
        if kind not in SUPPORTED:
            a.status = "FAILED"
            a.result = f"not supported (this vehicle has: {', '.join(SUPPORTED)})"
            v.error("validationError", "WARNING", f"instant action {kind!r} is not supported",
                    [("actionId", a.action_id), ("actionType", kind)])
            return
        if kind == "startPause":
            v.operator.pause()
            a.status = "FINISHED"
        elif kind == "stopPause":
            v.operator.resume()
            a.status = "FINISHED"
        elif kind == "stateRequest":
            a.status = "FINISHED"
        elif kind == "factsheetRequest":
            v.publish_factsheet()
            a.status = "FINISHED"
        elif kind == "initPosition":
            self._init_position(a, params)
        elif kind == "cancelOrder":
            a.status = "RUNNING"
            if not v.request_cancel(a.action_id):
                a.status = "FAILED"
                v.error("noOrderToCancel", "WARNING", "cancelOrder: there is no order to cancel",
                        [("actionId", a.action_id)])

    def _init_position(self, a: ActionRecord, params: dict[str, Any]) -> None:
        v = self.v
        node = params.get("lastNodeId")
        if v.ex is not None or not isinstance(node, str) or node not in v.mission.grid:
            a.status = "FAILED"
            a.result = ("not while driving" if v.ex is not None else
                        f"lastNodeId must be a node of the map ({v.mission.grid.describe_nodes()})")
            return
        v.at_node = node
        v.anchor(node)
        v.rec.last_node_id, v.rec.last_node_seq = node, 0
        theta = params.get("theta")
        if isinstance(theta, int | float):
            v.heading = math.degrees(float(theta))
        v.rec.position_initialized = True
        a.status = "FINISHED"

    def cancelled(self, action_id: str) -> None:
        """The robot stands: every order action not done FAILED, the order's nodes and
        edges cleared (orderId and orderUpdateId kept), the cancel FINISHED."""
        rec = self.v.rec
        self.v.abort_actions()
        rec.held = None
        rec.driving = False
        cancel = rec.action(action_id)
        if cancel is not None:
            cancel.status = "FINISHED"
        self.v.changed()
