"""The state one run of the executive owns: the mission it runs, the clock's start and end,
the series measured tick by tick, the outcome and the end-path flags.

`RunState` holds it; `TickRecords` (record.py) turns it into a tick's trace record,
`RunSummaries` (summary.py) into the run's summary, and `Executive` (loop.py) runs the
ticks that change it. A run's state is never shared with another run.
"""

from __future__ import annotations

import collections
from collections.abc import Callable
from typing import IO, TYPE_CHECKING, Any

import py_trees
from py_trees.common import Status

from gridbt.bt.context import BLOCKED, RUN_KEYS, NavState, Outcome, RobotContext
from gridbt.hw.interfaces import Pose, SensorFrame
from gridbt.mission.loading import Mission
from gridbt.telemetry.trace import TreeTrace

if TYPE_CHECKING:
    from gridbt.bt.tree import MissionTree


def _round(v: float, nd: int = 2) -> float:
    return round(float(v), nd)


def power_state(extra: dict[str, Any]) -> dict[str, Any]:
    """A Robotino 4's power as its REST base reports it (sensor extras): on external power,
    how many chargers, and charger 0's state word; for the trace and the summary."""
    charger = extra.get("charger0") or {}
    return {"ext_power": extra.get("ext_power"), "num_chargers": extra.get("num_chargers"),
            "charger0": charger.get("state")}


class RunState:
    """Everything one run measures and decides, given its first values."""

    def __init__(
        self,
        mission: Mission,
        tree: MissionTree,
        context: RobotContext,
        trace: IO[str] | None = None,
        truth: Callable[[], Pose] | None = None,
        tape_node: Callable[[str], tuple[float, float]] | None = None,
        settle: Callable[[], Pose] | None = None,
    ) -> None:
        self.mission = mission
        self.mtree = tree
        self.context = context
        self.trace = trace
        self.truth = truth
        self.tape_node = tape_node or mission.grid.position  # where the tape really is
        #: the simulator's "let the robot come to rest, give its true pose" (None on
        #: hardware): ground truth at the end of a run
        self.settle = settle
        #: `final_error_mm` and `final_heading_error_deg`, once measured at rest, and when
        #: and where the robot came to rest
        self.final_truth: dict[str, float] = {}
        self.rest: dict[str, Any] = {}
        self.tree = py_trees.trees.BehaviourTree(tree.root)
        self.ticks = 0
        self.status = Status.INVALID
        self.outcome = Outcome()
        self.nav = NavState(node=mission.start.node, heading=float(mission.start.heading))
        self.error: str | None = None
        self.cross_track: list[float] = []
        self.path: list[tuple[float, float]] = []
        self.times: list[float] = []
        # per tick, aligned with `times` (the plot's time panel): measured and commanded
        # speed (mm/s), cross-track to the tape (truth, mm; NaN off an edge) and the
        # camera's line offset (mm; NaN when there is none)
        self.speed_mm_s: list[float] = []
        self.setpoint_mm_s: list[float] = []
        self.cross_track_at: list[float] = []
        self.line_offset_mm: list[float] = []
        self.odom_path: list[tuple[float, float]] = []
        self.event_log: list[dict[str, Any]] = []
        self.start_time = 0.0
        self.end_time: float | None = None    # when the tree left RUNNING
        self.sensors: SensorFrame | None = None
        self.contacts = 0
        self._bumper = False
        self.truth_phi_deg: float | None = None
        self.tree_trace = TreeTrace()
        #: per stop reached: its number, node, mission time and how far from the node the
        #: robot stood (ground truth in the simulator, else odometry)
        self.arrivals: list[dict[str, Any]] = []
        #: this tick's trace record (built whether or not a trace is written; recorders
        #: such as the MCAP writer read it from a tick observer)
        self.record: dict[str, Any] | None = None
        #: an end asked for from outside the tree (a signal): (reason, detail)
        self.end_request: tuple[str, str | None] | None = None
        #: the end path has begun (the tree is being or has been stopped)
        self.ending = False
        #: the end record has been built (and written, unless the trace failed)
        self.finished = False
        self._trace_failed = False
        self._recorded_events: list[dict[str, Any]] | None = None
        #: every node reached, in order (the start first)
        self.nodes_reached: list[str] = [mission.start.node]
        #: events from other threads (the control channel), taken into the next tick
        self.inbox: collections.deque[dict[str, Any]] = collections.deque()
        #: keys added to the trace's first record (the control socket's path)
        self.first_info: dict[str, Any] = {}
        self.bb = py_trees.blackboard.Client(name="Executive")
        for key in RUN_KEYS:
            self.bb.register_key(key, access=py_trees.common.Access.WRITE)

    @property
    def blocked_edges(self) -> list[tuple[str, str]]:
        """Edges blocked in this run that exist on the grid, sorted."""
        return self.mission.grid.with_blocked(BLOCKED.read(self.bb)).blocked
