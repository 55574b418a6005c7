"""The factsheet (§6.15 of VDA 5050): what the vehicle is (an omni robot, line-guided on
tape), its speeds and accelerations (from the mission's control section) and size (the
simulator's body: Robotino Ø370 mm, 210 mm high), protocol limits and the actions it
supports with their parameters."""

from __future__ import annotations

from typing import Any

from gridbt.fleet.settings import INSTANT_ACTIONS as SUPPORTED
from gridbt.fleet.topics import Identity
from gridbt.mission.loading import Mission

#: Robotino's height (the body without a payload), m
HEIGHT_M = 0.21

#: parameters of gridbt's node actions: action type -> [(key, valueDataType, description)]
ACTION_PARAMETERS: dict[str, list[tuple[str, str, str]]] = {
    "wait": [("seconds", "FLOAT", "how long to stand still, s")],
    "snapshot": [("path", "STRING", "image file to write the camera frame to")],
    "signal": [("output", "INTEGER", "digital output of the I/O board, 0-7"),
               ("pulse_s", "FLOAT", "how long the output stays on, s")],
    "initPosition": [("x", "FLOAT", "m"), ("y", "FLOAT", "m"), ("theta", "FLOAT", "rad"),
                     ("mapId", "STRING", "the map"), ("lastNodeId", "STRING", "the node")],
}


def _action(kind: str, scopes: list[str], description: str, major: int) -> dict[str, Any]:
    out: dict[str, Any] = {"actionType": kind, "actionScopes": scopes,
                           "actionDescription": description}
    params = ACTION_PARAMETERS.get(kind)
    if params:
        out["actionParameters"] = [{"key": k, "valueDataType": t, "description": d,
                                    "isOptional": False} for k, t, d in params]
    # 2.x's published schema declares blockingTypes an array whose value must be one of
    # the strings NONE/SOFT/HARD, which no value can be: the field (optional) is left out
    if major >= 3:
        for p in out.get("actionParameters", []):
            if p["valueDataType"] == "FLOAT":   # 3.0 has NUMBER, not FLOAT
                p["valueDataType"] = "NUMBER"
        if "NODE" in scopes:     # gridbt.fleet.actions runs each of them
            out["blockingTypes"] = ["NONE", "SINGLE", "SOFT", "HARD"]
        out["pauseAllowed"] = kind in ("wait", "signal")    # both carry on where they were
        out["cancelAllowed"] = "NODE" in scopes
    return out


def factsheet_body(mission: Mission, ident: Identity, order_actions: list[str]) -> dict[str, Any]:
    """The factsheet message without its header."""
    c = mission.control
    diameter = 2 * mission.sim.body.radius_mm / 1000.0
    major = ident.major
    actions = [_action(k, ["NODE", "EDGE"], "gridbt node action, at a node or on an edge, "
                       "run as its blockingType says", major) for k in order_actions]
    actions += [_action(k, ["INSTANT"], "instant action", major) for k in SUPPORTED]
    body: dict[str, Any] = {
        "typeSpecification": {
            "seriesName": "gridbt", "seriesDescription": "camera-guided omni robot on taped "
            "floor grids (Festo Robotino)",
            "agvKinematic": "OMNI", "agvClass": "CARRIER", "maxLoadMass": 0.0,
            "localizationTypes": ["GRID"], "navigationTypes": ["PHYSICAL_LINE_GUIDED"]},
        "physicalParameters": {
            "speedMin": round(c.min_speed_mm_s / 1000.0, 3),
            "speedMax": round(c.speed_mm_s / 1000.0, 3),
            "accelerationMax": round(c.accel_mm_s2 / 1000.0, 3),
            "decelerationMax": round(c.decel_mm_s2 / 1000.0, 3),
            "heightMin": HEIGHT_M, "heightMax": HEIGHT_M,
            "width": round(diameter, 3), "length": round(diameter, 3)},
        "protocolLimits": {
            "maxStringLens": {}, "maxArrayLens": {},
            "timing": {"minOrderInterval": 0.05, "minStateInterval": 0.05,
                       "defaultStateInterval": 30.0}},
        "protocolFeatures": {
            "optionalParameters": [
                {"parameter": "order.edges.maxSpeed", "support": "SUPPORTED"},
                {"parameter": "order.nodes.nodePosition", "support": "SUPPORTED"}],
            "agvActions": actions},
        "agvGeometry": {},
        "loadSpecification": {},
    }
    if major < 3:
        return body
    body["protocolLimits"]["timing"]["visualizationInterval"] = \
        mission.vda5050.visualization_interval_s
    body["protocolFeatures"]["optionalParameters"][0]["parameter"] = "order.edges.maximumSpeed"
    body["typeSpecification"].update(agvKinematic="OMNIDIRECTIONAL")
    renamed: dict[str, Any] = _renamed(body)
    return renamed


#: 2.x factsheet keys and their 3.0 names (§7.10 of 3.0)
V3_KEYS = {
    "agvKinematic": "mobileRobotKinematics", "agvClass": "mobileRobotClass",
    "maxLoadMass": "maximumLoadMass", "speedMin": "minimumSpeed", "speedMax": "maximumSpeed",
    "accelerationMax": "maximumAcceleration", "decelerationMax": "maximumDeceleration",
    "heightMin": "minimumHeight", "heightMax": "maximumHeight",
    "maxStringLens": "maximumStringLengths", "maxArrayLens": "maximumArrayLengths",
    "minOrderInterval": "minimumOrderInterval", "minStateInterval": "minimumStateInterval",
    "agvActions": "mobileRobotActions", "agvGeometry": "mobileRobotGeometry"}


def _renamed(value: Any) -> Any:
    """`value` with every 2.x key that 3.0 renamed under its 3.0 name (keys only)."""
    if isinstance(value, dict):
        return {V3_KEYS.get(k, k): _renamed(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_renamed(v) for v in value]
    return value
