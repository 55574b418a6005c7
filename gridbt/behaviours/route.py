"""Route planning inside the tree: plan from where the robot stands and install the route."""

from __future__ import annotations

from collections.abc import Callable

from py_trees.common import Access, Status

from gridbt.behaviours.context import BLOCKED, MOTIONS, NAV, OUTCOME, PLAN, NavState, RobotBehaviour
from gridbt.motions import Motion
from gridbt.routing import RoutePlanner

#: install(motions, route) puts a fresh route subtree into the running tree.
Installer = Callable[[list[Motion], list[str]], None]


class PlanRoute(RobotBehaviour):
    """Plan route — run the mission's planner from the current node and heading.

    Writes the plan and its motions to the blackboard and, when the tree's route differs,
    installs a new route subtree. FAILURE with reason "no route" when the goal is unreachable.
    """

    def __init__(self, planner: RoutePlanner, install: Installer,
                 name: str = "Plan route") -> None:
        super().__init__(name)
        self.planner = planner
        self.install = install
        self.bb = self.attach_blackboard_client(name=name)
        for key in (PLAN, MOTIONS, OUTCOME):
            self.bb.register_key(key, access=Access.WRITE)
        self.bb.register_key(NAV, access=Access.READ)
        self.bb.register_key(BLOCKED, access=Access.READ)

    def update(self) -> Status:
        nav: NavState = self.bb.get(NAV)
        result, motions = self.planner(nav.node, nav.heading, self.bb.get(BLOCKED))
        if not result.ok:
            self.bb.get(OUTCOME).set("no route", result.reason)
            self.context.event("no route", reason=result.reason)
            self.feedback_message = result.reason or "no route"
            return Status.FAILURE
        self.bb.set(PLAN, result)
        self.bb.set(MOTIONS, motions)
        self.install(motions, list(result.route))
        self.context.event("planned", route=list(result.route), cost=result.cost)
        self.feedback_message = " ".join(result.route)
        return Status.SUCCESS
