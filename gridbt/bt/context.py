"""What behaviours share: the blackboard keys and their types, the robot facade, the operator.

Behaviours receive a RobotContext through `setup(context=...)` (py_trees passes setup
kwargs down the tree) and never touch an adapter directly. Everything a run changes lives
on the blackboard under the keys below (the executive writes their first values before
the first tick), never on the mission.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Generic, TypeVar

import py_trees

from gridbt.control.calib_check import CalibrationCheck
from gridbt.control.evidence import NodeEvidence
from gridbt.control.frame_delay import FrameDelay
from gridbt.hw.interfaces import Base, Camera, Clock, Frame, SensorFrame, Velocity
from gridbt.perception.camera import CameraModel

if TYPE_CHECKING:
    from gridbt.perception.observation import LineObservation
    from gridbt.planning.graph import PlanResult
    from gridbt.world.motions import Motion

@dataclass(frozen=True)
class Arrival:
    """How the robot came to rest at a node at the end of a straight run.

    `how`: "crossing" when the node's crossing tape was seen on the way and placed the
    stop, "odometry" when it was reckoned only (no crossing there, or none seen).
    `residual_mm`: where the robot thinks it stopped, + = short of the node. The
    directions (odometry frame, deg) are those of the node's crossing tape and of the tape
    it arrived on, for a turn at the node.
    """

    node: str
    how: str
    residual_mm: float
    at_rest: bool
    crossing_heading_deg: float | None = None
    line_heading_deg: float | None = None
    #: what the camera saw of the node against what was driven (None: not judged)
    evidence: NodeEvidence | None = None

    @property
    def unsure(self) -> str | None:
        """Why the arrival cannot be trusted, or None."""
        return None if self.evidence is None else self.evidence.unsure


@dataclass
class NavState:
    """Where the robot stands on the grid, and which motions of the route are done."""

    node: str
    heading: float
    done: set[int] = field(default_factory=set)
    edge: tuple[str, str] | None = None     # the edge being followed, if any
    edge_travelled_mm: float = 0.0          # how far along it (kept across a pause)
    last_node: str | None = None            # the node most recently left
    arrival: Arrival | None = None          # the last stop at a node (None while moving)


@dataclass
class Progress:
    """The mission's stops and how far along it is (the trace and the live display show it).

    `stops` are the stop nodes in the order they are visited; `current` is the index of the
    one the robot is on its way to (or at), `done` how many it has reached; `replans_then`
    is the run's re-plan count when the current leg was planned (more now: it was re-planned).
    """

    stops: tuple[str, ...] = ()
    current: int = 0
    done: int = 0
    replans_then: int = 0


@dataclass
class Outcome:
    """The mission's end reason, set by whichever behaviour ended it first."""

    reason: str | None = None
    detail: str | None = None

    def set(self, reason: str, detail: str | None = None) -> None:
        if self.reason is None:
            self.reason, self.detail = reason, detail


@dataclass
class ObstacleState:
    """An obstacle being handled: which edge it blocks, how it was found, since when, and
    which phases of the recovery are done."""

    edge: tuple[str, str]
    source: str            # "ir" or "bumper"
    since: float
    distance_mm: float | None = None
    waited: bool = False
    blocked: bool = False
    backed_off: bool = False


class Operator:
    """Pause / resume / quit commands from keys, signals or a script (thread-safe), and
    the events the operator's side posts for the trace (the control channel's requests)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._paused = False
        self._quit = False
        self._notes: list[tuple[str, dict[str, Any]]] = []
        self.history: list[str] = []

    def note(self, kind: str, **data: Any) -> None:
        """Post an event (from any thread): the next tick takes it into its record."""
        with self._lock:
            self._notes.append((kind, data))

    def take_notes(self) -> list[tuple[str, dict[str, Any]]]:
        """The events posted since the last call, oldest first (the executive's tick)."""
        with self._lock:
            notes, self._notes = self._notes, []
        return notes

    def pause(self) -> None:
        with self._lock:
            self._paused = True
            self.history.append("pause")

    def resume(self) -> None:
        with self._lock:
            self._paused = False
            self.history.append("resume")

    def toggle(self) -> None:
        with self._lock:
            self._paused = not self._paused
            self.history.append("pause" if self._paused else "resume")

    def quit(self) -> None:
        with self._lock:
            self._quit = True
            self.history.append("quit")

    @property
    def paused(self) -> bool:
        return self._paused

    @property
    def quit_requested(self) -> bool:
        return self._quit


@dataclass
class RobotContext:
    """The robot as behaviours see it: base, camera, clock, the last set-point and events."""

    base: Base
    camera: Camera
    clock: Clock
    operator: Operator = field(default_factory=Operator)
    setpoint: Velocity = field(default_factory=Velocity)
    events: list[dict[str, Any]] = field(default_factory=list)
    camera_model: CameraModel | None = None  # the camera's calibration: pixel -> floor point
    t0: float = 0.0  # clock time of mission time 0 (the executive sets it at the start)
    #: what the run measures of its own camera on the way (the first line run makes it;
    #: one per run of a mission, shared by its legs and re-plans)
    frame_delay: FrameDelay | None = None
    calibration: CalibrationCheck | None = None

    def self_check(self) -> dict[str, Any]:
        """The run's measurements of its own sensors, for the summary (`--json`)."""
        out: dict[str, Any] = {}
        if self.frame_delay is not None:
            est = self.frame_delay.estimate()
            out["frame_delay_ms"] = round(est.delay_ms, 1)
            out["frame_delay"] = est.to_json()
        if self.calibration is not None:
            out["calibration_check"] = self.calibration.estimate().to_json()
        return out

    def command(self, vx: float, vy: float, omega: float) -> None:
        """Send a velocity set-point (mm/s, deg/s) and remember it for the trace."""
        self.setpoint = Velocity(vx, vy, omega)
        self.base.set_velocity(vx, vy, omega)

    def stop(self) -> None:
        """Zero velocity now."""
        self.setpoint = Velocity()
        self.base.stop()

    def event(self, kind: str, **data: Any) -> None:
        """Record an event for this tick's trace record, at mission time (s since the start,
        as the records' `t`)."""
        self.events.append({"event": kind, "t": round(self.clock.now() - self.t0, 4), **data})


class RobotBehaviour(py_trees.behaviour.Behaviour):
    """A behaviour that acts through the RobotContext handed down by `setup(context=...)`."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self._context: RobotContext | None = None

    def setup(self, **kwargs: Any) -> None:
        """Take the RobotContext from `setup(context=...)` (py_trees passes it down the tree)."""
        context = kwargs.get("context")
        if context is not None:
            self._context = context

    @property
    def context(self) -> RobotContext:
        """The robot; a behaviour ticked without `setup(context=...)` is a programming error."""
        if self._context is None:
            raise RuntimeError(f"{self.name}: no RobotContext; call setup(context=...) first")
        return self._context

    @property
    def has_context(self) -> bool:
        """Was `setup(context=...)` called? (terminate() may run on a tree never set up.)"""
        return self._context is not None


T = TypeVar("T")


class Key(str, Generic[T]):
    """A blackboard key that knows what it holds: `KEY.read(bb)` is typed, `KEY.write(bb,
    value)` is checked by mypy. It is the key's name too (a str), so
    `bb.register_key(KEY, access=...)` takes it as py_trees expects."""

    __slots__ = ()

    def read(self, bb: py_trees.blackboard.Client) -> T:
        """The key's value on `bb` (the client must have registered it for reading)."""
        value: T = bb.get(self)
        return value

    def write(self, bb: py_trees.blackboard.Client, value: T) -> None:
        """Set the key's value on `bb` (the client must have registered it for writing)."""
        bb.set(self, value)


#: The blackboard keys (all at the root namespace), each with the type it holds.
SENSORS: Key[SensorFrame] = Key("sensors")        # latest SensorFrame, written before every tick
FRAME: Key[Frame | None] = Key("frame")           # latest camera Frame or None
LINE: Key[LineObservation | None] = Key("line")   # the observation a skill last acted on
PLAN: Key[PlanResult | None] = Key("plan")        # the current route's plan, None before the first
MOTIONS: Key[list[Motion]] = Key("motions")       # the current route's motions
NAV: Key[NavState] = Key("nav")                   # where the robot is on the grid, how far along
OUTCOME: Key[Outcome] = Key("outcome")            # why the mission ended
OBSTACLE: Key[ObstacleState | None] = Key("obstacle")  # the obstacle being handled, else None
BLOCKED: Key[frozenset[tuple[str, str]]] = Key("blocked")  # directed edges blocked in this run
REPLANS: Key[int] = Key("replans")                # re-plans done in this run
PROGRESS: Key[Progress] = Key("progress")         # the stops, the one being visited, how many done



class ReadsNav:
    """Mixin for a behaviour whose blackboard client `bb` registered `nav` and `sensors` for
    reading (or writing): the two typed views every motion and obstacle leaf needs."""

    bb: py_trees.blackboard.Client

    @property
    def nav(self) -> NavState:
        """Where the robot stands (blackboard `nav`)."""
        return NAV.read(self.bb)

    @property
    def sensors(self) -> SensorFrame:
        """This tick's sensor reading (blackboard `sensors`)."""
        return SENSORS.read(self.bb)

#: The blackboard keys a run owns, in the order the executive writes them before the first tick.
RUN_KEYS = (SENSORS, FRAME, LINE, NAV, OUTCOME, PLAN, MOTIONS, OBSTACLE, BLOCKED, REPLANS,
            PROGRESS)


def first_values(nav: NavState, outcome: Outcome | None = None,
                 progress: Progress | None = None) -> dict[str, Any]:
    """The value each run key starts with: nothing sensed, planned, blocked or done yet."""
    return {SENSORS: None, FRAME: None, LINE: None, NAV: nav, OUTCOME: outcome or Outcome(),
            PLAN: None, MOTIONS: [], OBSTACLE: None, BLOCKED: frozenset(), REPLANS: 0,
            PROGRESS: progress or Progress()}
