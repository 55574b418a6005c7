"""What FollowLine and Turn share: the context, the blackboard keys, the done-bookkeeping.

Progress lives on the blackboard (NavState), not in the Route sequence: a guard or a pause
interrupts the Route (py_trees resets a stopped sequence), and on resume every skill
whose motion is already done succeeds at once, so the route continues where it stopped.
"""

from __future__ import annotations

from py_trees.common import Access, Status

from gridbt.behaviours.context import FRAME, NAV, OUTCOME, SENSORS, NavState, RobotBehaviour


class Skill(RobotBehaviour):
    """A long-running motion of the route with index `index` in its motion list."""

    def __init__(self, name: str, index: int) -> None:
        super().__init__(name)
        self.index = index
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(SENSORS, access=Access.READ)
        self.bb.register_key(FRAME, access=Access.READ)
        self.bb.register_key(NAV, access=Access.WRITE)
        self.bb.register_key(OUTCOME, access=Access.WRITE)
        self._skip = False


    @property
    def nav(self) -> NavState:
        return self.bb.get(NAV)

    def initialise(self) -> None:
        self._skip = self.index in self.nav.done
        if not self._skip:
            self.start()

    def update(self) -> Status:
        if self._skip:
            return Status.SUCCESS
        return self.step()

    def terminate(self, new_status: Status) -> None:
        if self._skip or self.context is None:
            return
        if new_status == Status.SUCCESS:
            self.nav.done.add(self.index)
            self.finish()
        elif self.status == Status.RUNNING:
            self.interrupted(new_status)

    def fail(self, reason: str, detail: str | None = None) -> Status:
        """Stop, record why, and fail the route."""
        self.context.stop()
        self.bb.get(OUTCOME).set(reason, detail)
        self.context.event("failure", reason=reason, skill=self.name, detail=detail)
        self.feedback_message = reason
        return Status.FAILURE

    # ----- for subclasses -------------------------------------------------------------
    def start(self) -> None:
        """Begin (or resume) the motion."""

    def step(self) -> Status:
        """One non-blocking control step."""
        raise NotImplementedError

    def finish(self) -> None:
        """The motion is done: update where the robot stands."""

    def interrupted(self, new_status: Status) -> None:
        """A guard, a pause or a failure elsewhere stopped the motion: hold still, keep progress."""
        self.context.stop()
