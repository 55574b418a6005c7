"""Route planning inside the tree: plan from where the robot stands and install the route."""

from __future__ import annotations

from collections.abc import Callable

from py_trees.common import Access, Status

from gridbt.bt.context import (
    BLOCKED,
    MOTIONS,
    NAV,
    OUTCOME,
    PLAN,
    PROGRESS,
    REPLANS,
    NavState,
    Progress,
    RobotBehaviour,
)
from gridbt.mission.legs import RoutePlanner
from gridbt.planning.searches import failure_name
from gridbt.world.motions import Motion

#: install(motions, route) puts a fresh route subtree into the running tree.
Installer = Callable[[list[Motion], list[str]], None]


class PlanRoute(RobotBehaviour):
    """Plan route — run the mission's planner from the current node and heading.

    Writes the plan and its motions to the blackboard and installs a new route subtree
    (its motions not done yet). With `leg` (a stop's "Plan route to C") the progress
    says that stop is the one being visited now. FAILURE with reason "no route" when the
    goal is unreachable.
    """

    def __init__(self, planner: RoutePlanner, install: Installer,
                 name: str = "Plan route", leg: int | None = None) -> None:
        super().__init__(name)
        self.planner = planner
        self.install = install
        self.leg = leg
        self.bb = self.attach_blackboard_client(name=name)
        for key in (PLAN, MOTIONS, OUTCOME, NAV, PROGRESS):
            self.bb.register_key(key, access=Access.WRITE)
        self.bb.register_key(BLOCKED, access=Access.READ)
        self.bb.register_key(REPLANS, access=Access.READ)

    def update(self) -> Status:
        nav: NavState = NAV.read(self.bb)
        if self.leg is not None:
            progress: Progress = PROGRESS.read(self.bb)
            progress.current = self.leg
            progress.replans_then = int(REPLANS.read(self.bb))
        result, motions = self.planner(nav.node, nav.heading, BLOCKED.read(self.bb))
        if not result.ok:
            name = failure_name(result)
            OUTCOME.read(self.bb).set(name, result.reason)
            self.context.event("no route", reason=result.reason)
            self.feedback_message = result.reason or name
            return Status.FAILURE
        PLAN.write(self.bb, result)
        MOTIONS.write(self.bb, motions)
        nav.done.clear()   # a new route: none of its motions is done
        self.install(motions, list(result.route))
        self.context.event("planned", route=list(result.route), cost=result.cost)
        self.feedback_message = " ".join(result.route)
        return Status.SUCCESS
