"""NodeActions: the actions of a stop, run in order on arrival at a node, before the next
motion (`behaviours.at_nodes` in the mission file; reusable for any stop of a route)."""

from __future__ import annotations

from collections.abc import Iterator
from collections.abc import Sequence as Seq
from typing import Any

import py_trees
from py_trees.common import Access, Status
from py_trees.composites import Sequence

from gridbt.bt.context import NAV, OUTCOME, NavState, RobotContext
from gridbt.bt.skills.base import RouteStep


class NodeActions(RouteStep, Sequence):
    """At H — run `actions` in order at `node`; a step of the Route with its own index.

    The actions are children in the tree, so `dot`, the live display and the trace show
    each one. Every finished action stays finished across a pause; the interrupted one is
    ticked again (the built-ins carry on where they were). Once all are done the step is
    done for the rest of the route. An action that fails fails the route; the mission's
    reason is "<action> failed" unless the action gave one.
    """

    def __init__(self, index: int, node: str, actions: Seq[py_trees.behaviour.Behaviour],
                 name: str | None = None) -> None:
        super().__init__(name or f"At {node}", memory=True, children=list(actions))
        self.index = index
        self.node = node
        self._next = 0                       # the first action not finished yet
        self._context: RobotContext | None = None
        self.bb = self.attach_blackboard_client(name=self.name)
        self.bb.register_key(NAV, access=Access.WRITE)
        self.bb.register_key(OUTCOME, access=Access.WRITE)

    def setup(self, **kwargs: Any) -> None:
        """Keep the RobotContext (children get theirs from the tree's setup)."""
        context = kwargs.get("context")
        if context is not None:
            self._context = context

    @property
    def nav(self) -> NavState:
        nav: NavState = self.bb.get(NAV)
        return nav

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.status != Status.RUNNING:
            if self.index in self.nav.done:  # done before a pause: not again
                self.status = Status.SUCCESS
                self.feedback_message = "done"
                yield self
                return
            if self._context is not None:
                self._context.stop()
                if self._next == 0:
                    self._context.event("node actions", node=self.node,
                                        actions=[c.name for c in self.children])
        while self._next < len(self.children):
            child = self.children[self._next]
            self.current_child = child
            yield from child.tick()
            if child.status == Status.RUNNING:
                self.status = Status.RUNNING
                yield self
                return
            if child.status != Status.SUCCESS:
                self.bb.get(OUTCOME).set(f"{child.name} failed", child.feedback_message or None)
                if self._context is not None:
                    self._context.stop()
                    self._context.event("failure", reason=f"{child.name} failed",
                                        node=self.node)
                self._next = 0
                self.stop(Status.FAILURE)
                yield self
                return
            self._next += 1
        self._next = 0
        self.nav.done.add(self.index)
        self.stop(Status.SUCCESS)
        yield self
