"""Order actions (node and edge actions) run as the standard's `blockingType` says (§6.12 of
VDA 5050 2.1, Table 3 and Figure 17; §6.2.2 of 3.0, Figure 11):

- NONE: runs beside other actions and while the robot drives;
- SINGLE (3.0): runs alone (the actions before it finished first), the robot may drive;
- SOFT: runs beside other actions, the robot does not drive while it is left;
- HARD: runs alone, the robot does not drive.

Actions are triggered when the robot traverses their node or enters their edge (§6.10.2):
they join one queue in the order of their `actions` array. Each turn the queue is walked
from its head: parallel actions (NONE, SOFT) start together; an exclusive one (SINGLE,
HARD) starts once everything before it is FINISHED or FAILED, and nothing after it starts
until it is done. Driving is blocked while a SOFT or HARD action is left in the queue.
An edge's actions end when the robot leaves the edge (its end node is traversed).

Action states (Figure 16 / Table 2): WAITING (not yet triggered), INITIALIZING (triggered,
waiting for its turn in the queue or for the robot to stand), RUNNING, PAUSED (the
master's startPause: the behaviour is stopped and keeps what it has done), FINISHED,
FAILED (with the behaviour's reason as the result).

Each action is the gridbt node action its type names (`wait`, `snapshot`, `signal`, a
user's `module:Class`), a py_trees behaviour ticked here, outside the driving tree, with
the robot's context; one that may run while the robot drives gets a context whose motion
commands go nowhere (a `wait` beside driving must not stop the robot).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import py_trees
from py_trees.common import Access, Status

from gridbt.bt.context import FRAME, OUTCOME, Outcome, RobotContext
from gridbt.errors import ConfigError
from gridbt.fleet.messages import VehicleRecord
from gridbt.fleet.orders import OrderAction, OrderRefusal
from gridbt.mission.plugins import ActionEntry, PluginSpec, resolve_actions

#: gridbt's own node actions, by the action type a master names
BUILTIN_ACTIONS = ("wait", "snapshot", "signal")
#: blocking types under which the robot may not drive, and those that run alone
STOPS_DRIVING = ("SOFT", "HARD")
EXCLUSIVE = ("SINGLE", "HARD")
DONE = ("FINISHED", "FAILED")


def action_types(user: dict[str, str]) -> set[str]:
    return set(BUILTIN_ACTIONS) | set(user)


def action_specs(actions: list[OrderAction], user: dict[str, str],
                 base_dir: Path) -> tuple[PluginSpec, ...]:
    """The order's actions as gridbt node actions (`actionParameters` as their args); bad
    parameters are an orderError naming the action."""
    out: list[PluginSpec] = []
    for act in actions:
        entry = ActionEntry(use=user.get(act.action_type, act.action_type),
                            name=f"{act.action_type} {act.action_id}", args=dict(act.params))
        try:
            out += resolve_actions([entry], base_dir, f"action {act.action_id}")
        except ConfigError as exc:
            raise OrderRefusal("orderError", f"action {act.action_id} ({act.action_type}): "
                               f"{exc}", [("actionId", act.action_id)]) from None
    return tuple(out)


def blocks_driving(actions: list[OrderAction]) -> bool:
    """Does any of these actions keep the robot from driving once triggered?"""
    return any(a.blocking_type in STOPS_DRIVING for a in actions)


class _NoMotion:
    """A RobotContext for an action that runs while the robot drives: everything but the
    motion commands (a `wait` says stop every tick; the driving tree owns the wheels)."""

    def __init__(self, context: RobotContext) -> None:
        self._context = context

    def __getattr__(self, name: str) -> Any:
        return getattr(self._context, name)

    def stop(self) -> None:
        """No effect: the robot may drive while this action runs."""

    def command(self, vx: float, vy: float, omega: float) -> None:
        """No effect: the robot may drive while this action runs."""


@dataclass
class _Running:
    """One triggered action: the order's action, its behaviour, where it came from."""

    action: OrderAction
    behaviour: py_trees.behaviour.Behaviour
    edge_id: str | None                 # the edge it belongs to (None: a node's)
    started: bool = False
    outcome: Outcome = field(default_factory=Outcome)


class ActionQueue:
    """The vehicle's triggered order actions, ticked by its thread (between the driving
    tree's ticks and while it stands); states go to the record, `changed()` after each."""

    def __init__(self, rec: VehicleRecord, context: Callable[[], RobotContext],
                 user_actions: dict[str, str], base_dir: Path,
                 changed: Callable[[], None], flush: Callable[[], None]) -> None:
        self.rec = rec
        self._context = context
        self.user_actions = user_actions
        self.base_dir = base_dir
        self.changed = changed
        self.flush = flush              # publish a state now (so each step is seen once)
        self.queue: list[_Running] = []
        self.triggered: set[str] = set()
        self.paused = False
        self.bb = py_trees.blackboard.Client(name="VDA 5050 actions")
        self.bb.register_key(FRAME, access=Access.WRITE)
        self.bb.register_key(OUTCOME, access=Access.WRITE)

    # ----- what the vehicle asks -----------------------------------------------------------
    def blocks_driving(self) -> bool:
        """Is a SOFT or HARD action left (the robot shall not drive)?"""
        return any(r.action.blocking_type in STOPS_DRIVING for r in self.queue)

    def trigger(self, actions: list[OrderAction], edge_id: str | None = None) -> None:
        """The robot has traversed the node or entered the edge these actions belong to:
        each not yet triggered joins the queue, INITIALIZING (a bad parameter: FAILED); a
        state says so before any of them is ticked."""
        before = len(self.triggered)
        for act in actions:
            state = self.rec.action(act.action_id)
            if act.action_id in self.triggered or state is None or state.status != "WAITING":
                continue
            self.triggered.add(act.action_id)
            try:
                spec, = action_specs([act], self.user_actions, self.base_dir)
                behaviour = spec.build()
                behaviour.setup(context=self._context_for(act))
            except (OrderRefusal, ValueError, TypeError) as exc:
                state.status, state.result = "FAILED", str(exc)[:200]
                self.changed()
                continue
            self.queue.append(_Running(act, behaviour, edge_id))
            state.status = "INITIALIZING"
            self.changed()
        if len(self.triggered) > before:
            self.flush()

    def tick(self, driving: bool, sensed: bool) -> None:
        """One turn of the queue (module doc); SOFT and HARD actions start only once the
        robot stands (`driving` False). `sensed`: the driving tree's executive has just
        written this tick's camera frame; else one is grabbed here for the actions."""
        if self.paused or not self.queue:
            return
        if not sensed:
            self.bb.set(FRAME, self._context().camera.grab())
        before_done = True               # everything ahead of this one is done
        for run in list(self.queue):
            exclusive = run.action.blocking_type in EXCLUSIVE
            if exclusive and not before_done:
                break
            if run.started or not (driving and run.action.blocking_type in STOPS_DRIVING):
                self._tick_one(run)
            if self._status(run) not in DONE:
                before_done = False
            if exclusive and not before_done:
                break
        self.queue = [r for r in self.queue if self._status(r) not in DONE]

    def left_edge(self, edge_ids: set[str]) -> None:
        """The robot left these edges: their actions still running are ended, FINISHED."""
        for run in [r for r in self.queue if r.edge_id in edge_ids]:
            self._end(run, "FINISHED", "ended at the end of its edge")

    def set_paused(self, paused: bool) -> None:
        """startPause / stopPause: running actions are stopped (they keep what they have
        done) and PAUSED; on resume they are ticked again, RUNNING."""
        if paused == self.paused:
            return
        self.paused = paused
        for run in self.queue:
            state = self.rec.action(run.action.action_id)
            if not run.started or state is None:
                continue
            if paused:
                run.behaviour.stop(Status.INVALID)
                state.status = "PAUSED"
            else:
                state.status = "RUNNING"
        self.changed()

    def abort(self) -> None:
        """A cancel or a failed order: every action in the queue is stopped, FAILED; the
        actions not yet triggered too (WAITING -> FAILED, "abort action via cancel")."""
        for run in list(self.queue):
            self._end(run, "FAILED", "aborted: the order was cancelled or failed")
        for a in self.rec.actions:
            if not a.instant and a.status not in DONE:
                a.status = "FAILED"
        self.queue = []
        self.changed()

    def forget(self) -> None:
        """A new order: the ids of the old one's actions may come again."""
        self.triggered = {r.action.action_id for r in self.queue}

    # ----- inside ---------------------------------------------------------------------------
    def _context_for(self, act: OrderAction) -> Any:
        ctx = self._context()
        return ctx if act.blocking_type in STOPS_DRIVING else _NoMotion(ctx)

    def _status(self, run: _Running) -> str:
        state = self.rec.action(run.action.action_id)
        return "FAILED" if state is None else state.status

    def _tick_one(self, run: _Running) -> None:
        state = self.rec.action(run.action.action_id)
        if state is None:
            return
        # the action's failure is its own (its reason is the result, not the drive's end)
        outer = self.bb.get(OUTCOME) if self.bb.exists(OUTCOME) else None
        self.bb.set(OUTCOME, run.outcome)
        try:
            run.behaviour.tick_once()
        finally:
            if outer is not None:
                self.bb.set(OUTCOME, outer)
        status = run.behaviour.status
        if not run.started:
            run.started = True
            state.status = "RUNNING"
            self.changed()
            if status != Status.RUNNING:
                self.flush()             # RUNNING is seen before FINISHED / FAILED
        if status == Status.SUCCESS:
            state.status = "FINISHED"
            self.changed()
        elif status in (Status.FAILURE, Status.INVALID):
            reason = run.outcome.detail or run.outcome.reason or run.behaviour.feedback_message
            state.status, state.result = "FAILED", (reason or "failed")[:200]
            self.changed()

    def _end(self, run: _Running, status: str, result: str) -> None:
        state = self.rec.action(run.action.action_id)
        if run.started and run.behaviour.status == Status.RUNNING:
            run.behaviour.stop(Status.INVALID)
        if state is not None and state.status not in DONE:
            state.status = status
            if status == "FAILED" or not state.result:
                state.result = result
        if run in self.queue:
            self.queue.remove(run)
        self.changed()
