"""Mission section `vda5050:`: how `gridbt agv` meets its master control (VDA 5050)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from gridbt.config.schema import doc

VERSIONS = ("2.0", "2.1", "3.0")
#: the instant actions a gridbt vehicle carries out
INSTANT_ACTIONS = ("startPause", "stopPause", "cancelOrder", "stateRequest",
                   "factsheetRequest", "initPosition")


@dataclass(frozen=True)
class Vda5050Config:
    """Mission section `vda5050:`: the vehicle's identity, broker and rates (`gridbt agv`)."""

    broker: str = doc("MQTT broker, mqtt://HOST:PORT (`--broker`)", "mqtt://127.0.0.1:1883")
    manufacturer: str = doc("the vehicle's manufacturer in topics and headers", "gridbt")
    serial_number: str | None = doc("the vehicle's serial number (`--serial-number`; default: "
                                    "the mission's robot name, `r1`)", None)
    version: Literal["2.0", "2.1", "3.0"] = doc("VDA 5050 protocol version spoken", "2.1")
    interface_name: str | None = doc("first topic level (default: `uagv` for 2.x, `vda5050` "
                                     "for 3.0)", None)
    map_id: str | None = doc("the map id of every node and position (default: the grid's name)",
                             None)
    state_interval_s: float = doc("publish `state` at least this often, s", 30.0, gt=0,
                                  le=3600)
    visualization_interval_s: float = doc("publish `visualization` this often (0: never), s",
                                          1.0, ge=0, le=3600)
    actions: dict[str, str] = doc("action type: `module:Class` of a user's node action, "
                                  "beside the built-ins wait, snapshot, signal", {})
