"""The messages a gridbt vehicle publishes, for VDA 5050 2.0/2.1 and 3.0, from the
vehicle's own record (`VehicleRecord`). Field names follow the standard's text:

- 2.x: `batteryState`, `agvPosition`, action states of orders and instant actions together
  in `actionStates`;
- 3.0: `powerSupply`, `mobileRobotPosition`, instant actions in `instantActionStates`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from gridbt.fleet.orders import HeldOrder

#: battery voltage of an empty and a full Robotino pack (2 x 12 V lead-acid), V
BATTERY_EMPTY_V, BATTERY_FULL_V = 22.0, 26.0


@dataclass
class ActionRecord:
    """An action's state as the vehicle reports it."""

    action_id: str
    action_type: str
    status: str = "WAITING"         # WAITING, INITIALIZING, RUNNING, PAUSED, FINISHED, FAILED
    description: str | None = None
    result: str | None = None
    instant: bool = False

    def to_json(self, major: int = 2) -> dict[str, Any]:
        # 2.x's JSON schemas have no PAUSED (its text has): a paused action is RUNNING there
        status = "RUNNING" if self.status == "PAUSED" and major < 3 else self.status
        out: dict[str, Any] = {"actionId": self.action_id, "actionType": self.action_type,
                               "actionStatus": status}
        if self.description:
            out["actionDescriptor" if major >= 3 else "actionDescription"] = self.description
        if self.result:
            out["actionResult" if major >= 3 else "resultDescription"] = self.result
        return out


@dataclass
class ErrorRecord:
    """One entry of `errors`: type, level (WARNING / FATAL), description, references."""

    error_type: str
    level: str
    description: str
    references: list[tuple[str, str]] = field(default_factory=list)
    #: the 3.0 type when it is not the 2.x one in 3.0's spelling (§6.1.4 of 3.0)
    v3_type: str | None = None

    def to_json(self, major: int = 2) -> dict[str, Any]:
        kind = self.error_type if major < 3 else self.v3_type or v3_error_type(self.error_type)
        out: dict[str, Any] = {"errorType": kind, "errorLevel": self.level,
                               "errorDescription": self.description}
        if self.references:
            out["errorReferences"] = [{"referenceKey": k, "referenceValue": v}
                                      for k, v in self.references]
        return out


#: 2.x error types and their 3.0 names (3.0 §6.1.4; the rest: camelCase to UPPER_SNAKE)
V3_ERROR_TYPES = {"validationError": "VALIDATION_FAILURE", "noRouteError": "NO_ROUTE_TO_TARGET",
                  "orderError": "INVALID_ORDER_ACTION",
                  "orderUpdateError": "OUTDATED_ORDER_UPDATE",
                  "noOrderToCancel": "NO_ORDER_TO_CANCEL"}


def v3_error_type(kind: str) -> str:
    if kind in V3_ERROR_TYPES:
        return V3_ERROR_TYPES[kind]
    return "".join("_" + c if c.isupper() else c.upper() for c in kind).lstrip("_")


@dataclass
class VehicleRecord:
    """Everything the state message says, kept by the vehicle's thread."""

    map_id: str
    order_id: str = ""
    update_id: int = 0
    last_node_id: str = ""
    last_node_seq: int = 0
    held: HeldOrder | None = None
    actions: list[ActionRecord] = field(default_factory=list)
    errors: list[ErrorRecord] = field(default_factory=list)
    driving: bool = False
    paused: bool = False
    new_base_request: bool = False
    distance_since_last_node_m: float = 0.0
    #: pose in the map frame: x, y (m), theta (rad)
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    position_initialized: bool = True
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)   # m/s, m/s, rad/s (robot frame)
    battery_v: float = BATTERY_FULL_V
    field_violation: bool = False
    bumper: bool = False

    def action(self, action_id: str) -> ActionRecord | None:
        for a in self.actions:
            if a.action_id == action_id:
                return a
        return None

    def busy(self) -> bool:
        """Still executing an order or waiting for an update (§6.6.2 step 3): nodes left
        to drive, or order actions neither FINISHED nor FAILED."""
        if self.held is not None and len(self.held.nodes) > 1:
            return True
        return any(not a.instant and a.status not in ("FINISHED", "FAILED")
                   for a in self.actions)

    def drop_errors(self, *types: str) -> None:
        self.errors = [e for e in self.errors if e.error_type not in types]


def _node_states(rec: VehicleRecord) -> list[dict[str, Any]]:
    held = rec.held
    if held is None:
        return []
    return [{"nodeId": n.node_id, "sequenceId": n.sequence_id, "released": n.released}
            for n in held.nodes[1:]]


def _edge_states(rec: VehicleRecord) -> list[dict[str, Any]]:
    held = rec.held
    if held is None:
        return []
    return [{"edgeId": e.edge_id, "sequenceId": e.sequence_id, "released": e.released}
            for e in held.edges]


def battery_charge(volts: float) -> float:
    """State of charge, percent, from the pack voltage (linear between empty and full)."""
    frac = (volts - BATTERY_EMPTY_V) / (BATTERY_FULL_V - BATTERY_EMPTY_V)
    return round(100.0 * min(1.0, max(0.0, frac)), 1)


def position(rec: VehicleRecord, major: int) -> dict[str, Any]:
    x, y, theta = rec.pose
    out: dict[str, Any] = {"x": round(x, 4), "y": round(y, 4),
                           "theta": round(math.remainder(theta, 2 * math.pi), 4),
                           "mapId": rec.map_id}
    if major < 3:
        out["positionInitialized"] = rec.position_initialized
    return out


def state_body(rec: VehicleRecord, major: int) -> dict[str, Any]:
    """The state message without its header."""
    vx, vy, omega = rec.velocity
    body: dict[str, Any] = {
        "orderId": rec.order_id, "orderUpdateId": rec.update_id,
        "lastNodeId": rec.last_node_id, "lastNodeSequenceId": rec.last_node_seq,
        "nodeStates": _node_states(rec), "edgeStates": _edge_states(rec),
        "driving": rec.driving, "paused": rec.paused, "newBaseRequest": rec.new_base_request,
        "distanceSinceLastNode": round(rec.distance_since_last_node_m, 3),
        "operatingMode": "AUTOMATIC",
        "errors": [e.to_json(major) for e in rec.errors],
        "velocity": {"vx": round(vx, 4), "vy": round(vy, 4), "omega": round(omega, 4)},
    }
    if major >= 3:   # a bumper is a protective field in 3.0; it needs no acknowledgement
        body["safetyState"] = {"activeEmergencyStop": "NONE",
                               "fieldViolation": rec.field_violation or rec.bumper}
    else:
        body["safetyState"] = {"eStop": "AUTOACK" if rec.bumper else "NONE",
                               "fieldViolation": rec.field_violation}
    order_actions = [a.to_json(major) for a in rec.actions if not a.instant]
    instant = [a.to_json(major) for a in rec.actions if a.instant]
    charge = battery_charge(rec.battery_v)
    if major >= 3:
        body["actionStates"] = order_actions
        body["instantActionStates"] = instant
        body["powerSupply"] = {"stateOfCharge": charge,
                               "batteryVoltage": round(rec.battery_v, 2), "charging": False}
        body["mobileRobotPosition"] = {**position(rec, major), "localized": True,
                                       "localizationScore": 1.0}
    else:
        body["actionStates"] = order_actions + instant
        body["batteryState"] = {"batteryCharge": charge,
                                "batteryVoltage": round(rec.battery_v, 2), "charging": False}
        body["agvPosition"] = position(rec, major)
    return body


def visualization_body(rec: VehicleRecord, major: int, state_header: int) -> dict[str, Any]:
    """The visualization message without its header (3.0: with the headerId of the last
    state it belongs to)."""
    vx, vy, omega = rec.velocity
    key = "mobileRobotPosition" if major >= 3 else "agvPosition"
    pos = position(rec, major)
    if major >= 3:
        pos.update({"localized": True, "localizationScore": 1.0})
    out: dict[str, Any] = {key: pos, "velocity": {"vx": round(vx, 4), "vy": round(vy, 4),
                                                  "omega": round(omega, 4)}}
    if major >= 3:
        out["referenceStateHeaderId"] = state_header
    return out
