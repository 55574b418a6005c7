"""A stop's actions: "Reached C" (progress, the arrival for the summary), then the wait and
the stop's own actions; all run by one NodeActions step at the end of the stop's route."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import py_trees
from py_trees.common import Access, Status

from gridbt.bt.context import PROGRESS, Progress, RobotBehaviour
from gridbt.bt.node_actions import Wait

if TYPE_CHECKING:
    from gridbt.mission.loading import Stop


class ReachStop(RobotBehaviour):
    """Reached C — count stop `number` (1-based, in visit order) as reached and say so
    (event "stop reached": the executive measures the arrival there)."""

    def __init__(self, number: int, node: str, name: str | None = None) -> None:
        super().__init__(name or f"Reached {node}")
        self.number = number
        self.node = node
        self.bb = self.attach_blackboard_client(name=self.name)
        self.bb.register_key(PROGRESS, access=Access.WRITE)

    def update(self) -> Status:
        progress: Progress = PROGRESS.read(self.bb)
        progress.done = max(progress.done, self.number)
        self.context.event("stop reached", stop=self.number, node=self.node)
        self.feedback_message = f"stop {self.number} of {len(progress.stops) or '?'}"
        return Status.SUCCESS


def stop_actions(stop: Stop, number: int) -> list[py_trees.behaviour.Behaviour]:
    """What the robot does at stop `number`: mark it reached, wait `wait_s`, run its actions."""
    out: list[Any] = [ReachStop(number, stop.node)]
    if stop.wait_s > 0:
        out.append(Wait(name=f"Wait {stop.wait_s:g} s", seconds=stop.wait_s))
    out += [spec.build() for spec in stop.actions]
    return out
