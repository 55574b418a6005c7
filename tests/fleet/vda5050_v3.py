"""VDA 5050 3.0 messages as pydantic models, written from the standard's text (VDA5050_EN.md
3.0, chapter 7: the tables of the connection, state, visualization and factsheet
messages). Bold fields are required, italic ones optional; unknown keys are refused.
These judge the 3.0 messages gridbt publishes (2.x ones are judged by vda5050-sdk's
bundled schemas)."""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    StrictStr,
    field_validator,
)

Number = StrictFloat | StrictInt
UInt32 = Annotated[StrictInt, Field(ge=0, le=2**32 - 1)]
#: YYYY-MM-DDTHH:mm:ss.fffZ
TIMESTAMP = re.compile(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(\.\d{1,3})?Z$")
ACTION_STATUS = Literal["WAITING", "INITIALIZING", "RUNNING", "PAUSED", "RETRIABLE",
                        "FINISHED", "FAILED"]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Header(Strict):
    headerId: UInt32
    timestamp: StrictStr
    version: StrictStr
    manufacturer: StrictStr
    serialNumber: StrictStr

    @field_validator("timestamp")
    @classmethod
    def _iso(cls, v: str) -> str:
        if not TIMESTAMP.match(v):
            raise ValueError(f"timestamp {v!r} is not YYYY-MM-DDTHH:mm:ss.fffZ")
        return v

    @field_validator("version")
    @classmethod
    def _v3(cls, v: str) -> str:
        if not re.match(r"^3\.\d+\.\d+$", v):
            raise ValueError(f"version {v!r} is not 3.[minor].[patch]")
        return v


class Connection(Header):
    connectionState: Literal["ONLINE", "OFFLINE", "HIBERNATING", "CONNECTION_BROKEN"]


class NodePosition(Strict):
    x: Number
    y: Number
    theta: Number | None = None
    mapId: StrictStr


class NodeState(Strict):
    nodeId: StrictStr
    sequenceId: UInt32
    nodeDescriptor: StrictStr | None = None
    released: StrictBool
    nodePosition: NodePosition | None = None


class EdgeState(Strict):
    edgeId: StrictStr
    sequenceId: UInt32
    edgeDescriptor: StrictStr | None = None
    released: StrictBool
    trajectory: dict[str, Any] | None = None


class MobileRobotPosition(Strict):
    x: Number
    y: Number
    theta: Annotated[Number, Field(ge=-3.1416, le=3.1416)]
    mapId: StrictStr
    localized: StrictBool
    localizationScore: Annotated[Number, Field(ge=0, le=1)] | None = None
    deviationRange: Number | None = None


class Velocity(Strict):
    vx: Number | None = None
    vy: Number | None = None
    omega: Number | None = None


class ActionState(Strict):
    actionId: StrictStr
    actionType: StrictStr | None = None
    actionDescriptor: StrictStr | None = None
    actionStatus: ACTION_STATUS
    actionResult: StrictStr | None = None


class PowerSupply(Strict):
    stateOfCharge: Annotated[Number, Field(ge=0, le=100)]
    batteryVoltage: Number | None = None
    batteryCurrent: Number | None = None
    batteryHealth: Annotated[StrictInt, Field(ge=0, le=100)] | None = None
    charging: StrictBool
    range: UInt32 | None = None


class Reference(Strict):
    referenceKey: StrictStr
    referenceValue: StrictStr


class Error(Strict):
    errorType: StrictStr
    errorReferences: list[Reference] | None = None
    errorDescription: StrictStr | None = None
    errorDescriptionTranslations: list[dict[str, str]] | None = None
    errorHint: StrictStr | None = None
    errorHintTranslations: list[dict[str, str]] | None = None
    errorLevel: Literal["WARNING", "URGENT", "CRITICAL", "FATAL"]

    @field_validator("errorType")
    @classmethod
    def _upper_snake(cls, v: str) -> str:   # the predefined values are all UPPER_SNAKE
        if not re.match(r"^[A-Z][A-Z0-9_]*$", v):
            raise ValueError(f"errorType {v!r} is not an UPPER_SNAKE name as 3.0 spells them")
        return v


class Info(Strict):
    infoType: StrictStr
    infoReferences: list[Reference] | None = None
    infoDescriptor: StrictStr | None = None
    infoLevel: Literal["DEBUG", "INFO"]


class SafetyState(Strict):
    activeEmergencyStop: Literal["MANUAL", "REMOTE", "NONE"]
    fieldViolation: StrictBool


class State(Header):
    maps: list[dict[str, Any]] | None = None
    zoneSets: list[dict[str, Any]] | None = None
    orderId: StrictStr
    orderUpdateId: UInt32
    lastNodeId: StrictStr
    lastNodeSequenceId: UInt32
    nodeStates: list[NodeState]
    edgeStates: list[EdgeState]
    plannedPath: dict[str, Any] | None = None
    intermediatePath: dict[str, Any] | None = None
    mobileRobotPosition: MobileRobotPosition | None = None
    velocity: Velocity | None = None
    loads: list[dict[str, Any]] | None = None
    driving: StrictBool
    paused: StrictBool | None = None
    newBaseRequest: StrictBool | None = None
    zoneRequests: list[dict[str, Any]] | None = None
    edgeRequests: list[dict[str, Any]] | None = None
    distanceSinceLastNode: Number | None = None
    actionStates: list[ActionState]
    instantActionStates: list[ActionState]
    zoneActionStates: list[ActionState] | None = None
    powerSupply: PowerSupply
    operatingMode: Literal["STARTUP", "AUTOMATIC", "SEMIAUTOMATIC", "INTERVENED", "MANUAL",
                           "SERVICE", "TEACH_IN"]
    errors: list[Error]
    information: list[Info] | None = None
    safetyState: SafetyState


class Visualization(Header):
    referenceStateHeaderId: UInt32
    plannedPath: dict[str, Any] | None = None
    intermediatePath: dict[str, Any] | None = None
    mobileRobotPosition: MobileRobotPosition | None = None
    velocity: Velocity | None = None


class TypeSpecification(Strict):
    seriesName: StrictStr
    seriesDescription: StrictStr | None = None
    mobileRobotKinematics: StrictStr
    mobileRobotClass: StrictStr
    maximumLoadMass: Number
    localizationTypes: list[StrictStr]
    navigationTypes: list[StrictStr]
    supportedZones: list[StrictStr] | None = None


class PhysicalParameters(Strict):
    minimumSpeed: Number
    maximumSpeed: Number
    minimumAngularSpeed: Number | None = None
    maximumAngularSpeed: Number | None = None
    maximumAcceleration: Number
    maximumDeceleration: Number
    minimumHeight: Number
    maximumHeight: Number
    width: Number
    length: Number


class Timing(Strict):
    minimumOrderInterval: Number
    minimumStateInterval: Number
    defaultStateInterval: Number | None = None
    visualizationInterval: Number | None = None


class ProtocolLimits(Strict):
    maximumStringLengths: dict[str, Any]
    maximumArrayLengths: dict[str, Any]
    timing: Timing


class OptionalParameter(Strict):
    parameter: StrictStr
    support: Literal["SUPPORTED", "REQUIRED"]
    description: StrictStr | None = None


class ActionParameterSpec(Strict):
    key: StrictStr
    valueDataType: Literal["BOOL", "NUMBER", "INTEGER", "STRING", "OBJECT", "ARRAY"]
    description: StrictStr | None = None
    isOptional: StrictBool | None = None


class MobileRobotAction(Strict):
    actionType: StrictStr
    actionDescription: StrictStr | None = None
    actionScopes: list[Literal["INSTANT", "NODE", "EDGE", "ZONE"]]
    actionParameters: list[ActionParameterSpec] | None = None
    actionResult: StrictStr | None = None
    blockingTypes: list[Literal["NONE", "SOFT", "SINGLE", "HARD"]] | None = None
    pauseAllowed: StrictBool
    cancelAllowed: StrictBool


class ProtocolFeatures(Strict):
    optionalParameters: list[OptionalParameter]
    mobileRobotActions: list[MobileRobotAction]


class Factsheet(Header):
    typeSpecification: TypeSpecification
    physicalParameters: PhysicalParameters
    protocolLimits: ProtocolLimits
    protocolFeatures: ProtocolFeatures
    mobileRobotGeometry: dict[str, Any]
    loadSpecification: dict[str, Any]
    mobileRobotConfiguration: dict[str, Any] | None = None


MODELS: dict[str, type[Header]] = {"connection": Connection, "state": State,
                                   "visualization": Visualization, "factsheet": Factsheet}


def v3_errors(name: str, message: dict[str, Any]) -> list[str]:
    """What the 3.0 text says is wrong with `message` on topic `name` (empty: valid)."""
    from pydantic import ValidationError

    try:
        MODELS[name].model_validate(message)
    except ValidationError as exc:
        return [f"{'/'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors()]
    return []
