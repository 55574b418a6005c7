"""Short actions used by the guards: stop safely with a reason, hold still while paused."""

from __future__ import annotations

from py_trees.common import Access, Status

from gridbt.bt.context import OUTCOME, RobotBehaviour


class SafeStop(RobotBehaviour):
    """Send zero velocity, record why the mission ends, and report the guard as handled."""

    def __init__(self, reason: str, name: str | None = None) -> None:
        super().__init__(name or f"Safe stop ({reason})")
        self.reason = reason
        self.bb = self.attach_blackboard_client(name=self.name)
        self.bb.register_key(OUTCOME, access=Access.WRITE)

    def update(self) -> Status:
        self.context.stop()
        outcome = OUTCOME.read(self.bb)
        if outcome.reason is None:
            self.context.event("guard", reason=self.reason)
        outcome.set(self.reason)
        return Status.SUCCESS


class HoldStill(RobotBehaviour):
    """Hold still while paused: zero velocity every tick, RUNNING until resumed."""

    def __init__(self, name: str = "Hold still") -> None:
        super().__init__(name)

    def initialise(self) -> None:
        self.context.event("paused")

    def update(self) -> Status:
        self.context.stop()
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.status == Status.RUNNING:
            self.context.event("resumed")
