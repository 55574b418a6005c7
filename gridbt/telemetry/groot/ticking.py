"""BehaviorTree.CPP's own tick rules, replayed on a `BtTree` whose leaves return what
gridbt's leaves returned: the transitions BT.CPP's loggers would see, in their order.

Groot2 expects a log of BT.CPP's statuses, which are not py_trees': BT.CPP sets a control
node RUNNING *before* it ticks its children, resets children to IDLE when a sequence or
fallback completes (`resetChildren`), halts every other child of a reactive node when one
is RUNNING (`haltChild`), and resets the root to IDLE when the tree completes
(`Tree::tickRoot`), and ticks the tree again within one `tickOnce()` when a node emitted
the wake-up signal (a `SequenceWithMemory` does after a child done from IDLE). A status
change is reported at the moment it happens (`setStatus`,
`resetStatus` notify the `StatusChangeLogger` only when the status really changes). The
rules here are those of BT.CPP 4's `src/controls/*.cpp`, `src/decorators/*.cpp`,
`TreeNode::executeTick` and `StatefulActionNode::tick`, written out in Python.

A leaf's return at a tick (`replay_code`) is the status gridbt recorded for it after
that tick; a leaf BT.CPP ticks that gridbt shows INVALID (it was stopped by then) returns
RUNNING. An `Action` leaf is a `StatefulActionNode` (ticked only while IDLE or RUNNING; a
completed one returns its status again), a `Condition` leaf a `SimpleConditionNode`.
"""

from __future__ import annotations

from gridbt.telemetry.groot.model import STATUS_CODE, BtNode, BtTree

IDLE, RUNNING, SUCCESS, FAILURE, SKIPPED = 0, 1, 2, 3, 4
#: The kinds whose status is replayed (a control without children is still a control:
#: a Route not planned yet is an empty Sequence, which BT.CPP ticks to SUCCESS)
LEAVES = ("Action", "Condition")


def replay_code(status: str) -> int:
    """What a replayed leaf returns for the py_trees status recorded after the tick."""
    code = STATUS_CODE.get(status, 0)
    return RUNNING if code == IDLE else code


class BtTicker:
    """A BT.CPP tree's statuses and control-node memory, ticked by `tick(returns)`;
    every transition goes to `transitions` as (uid, new status code)."""

    def __init__(self, tree: BtTree) -> None:
        self.tree = tree
        self.status = [IDLE] * (len(tree.nodes) + 1)    # by uid; [0] unused
        self.index = [0] * (len(tree.nodes) + 1)        # Sequence/Fallback current child
        self.running = [-1] * (len(tree.nodes) + 1)     # Reactive*: running child
        self.done: list[set[int]] = [set() for _ in range(len(tree.nodes) + 1)]  # Parallel
        self.transitions: list[tuple[int, int]] = []
        #: the tree's WakeUpSignal (a SequenceWithMemory emits it when it yields)
        self.woken = False
        self._returns: dict[int, int] = {}

    # ----- the status signal (TreeNode::setStatus / resetStatus) -----------------------
    def _set(self, node: BtNode, status: int) -> None:
        if self.status[node.uid] != status:
            self.status[node.uid] = status
            self.transitions.append((node.uid, status))

    def _reset(self, node: BtNode) -> None:
        self._set(node, IDLE)

    def _halt(self, node: BtNode) -> None:
        """TreeNode::haltNode (halt()), for every kind: children first, then itself."""
        if node.tag in ("Sequence", "Fallback", "ReactiveSequence", "ReactiveFallback"):
            self.index[node.uid] = 0
        if node.tag == "Parallel":
            self.done[node.uid].clear()
        for child in node.children:
            self._halt_child(child)
        self._reset(node)

    def _halt_child(self, child: BtNode) -> None:
        """ControlNode::haltChild: halt a RUNNING child, then reset it to IDLE."""
        if self.status[child.uid] == RUNNING:
            self._halt(child)
        self._reset(child)

    def _reset_children(self, node: BtNode) -> None:
        for child in node.children:
            self._halt_child(child)

    # ----- ticking ---------------------------------------------------------------------
    def tick(self, returns: dict[int, int]) -> int:
        """One `tree.tickOnce()`: `returns` is each leaf's return by uid; the root's
        status comes back (the root itself is reset to IDLE once it completes).

        As `Tree::tickRoot(ONCE_UNLESS_WOKEN_UP)`: while the root is RUNNING and a node
        has emitted the tree's wake-up signal, the root is ticked again at once (the
        leaves return the same); a signal left when the root was not RUNNING stays set
        for the next tick."""
        self._returns = returns
        status = self._execute(self.tree.root)
        while status == RUNNING and self.woken:
            self.woken = False
            status = self._execute(self.tree.root)
        if status in (SUCCESS, FAILURE):
            self._reset(self.tree.root)
        return status

    def halt(self) -> None:
        """`Tree::haltTree()`: the root halted, then (BT.CPP's "just in case") every node
        halted in pre-order, which resets to IDLE even the finished children a memory
        sequence kept; then the root reset."""
        self._halt(self.tree.root)
        for node in self.tree.nodes:
            self._halt(node)
        self._reset(self.tree.root)

    def _execute(self, node: BtNode) -> int:
        """TreeNode::executeTick: tick, then set the status (a SKIPPED one stays)."""
        status = self._tick(node)
        if status != SKIPPED:
            self._set(node, status)
        return status

    def _tick(self, node: BtNode) -> int:
        if node.kind in LEAVES:
            ret = self._returns.get(node.uid, RUNNING)
            if node.kind == "Condition" or self.status[node.uid] in (IDLE, RUNNING):
                return ret
            return self.status[node.uid]
        tag = node.tag
        if tag in ("ReactiveSequence", "ReactiveFallback"):
            return self._reactive(node, tag == "ReactiveSequence")
        if tag == "Parallel":
            return self._parallel(node)
        if node.kind == "Decorator" and node.children:
            return self._decorator(node)
        return self._sequential(node, tag)

    def _sequential(self, node: BtNode, tag: str) -> int:
        """Sequence, Fallback and SequenceWithMemory (any other control: a Sequence).
        A SequenceWithMemory whose child succeeded straight from IDLE, with children left,
        returns RUNNING and emits the wake-up signal (`SequenceWithMemory::tick`)."""
        fallback = tag == "Fallback"
        stop_on = SUCCESS if fallback else FAILURE
        self._set(node, RUNNING)
        kids = node.children
        while self.index[node.uid] < len(kids):
            child = kids[self.index[node.uid]]
            before = self.status[child.uid]
            status = self._execute(child)
            if status == RUNNING:
                return RUNNING
            if status == stop_on:
                if tag == "SequenceWithMemory":
                    for child in kids[self.index[node.uid]:]:
                        self._halt_child(child)
                else:
                    self._reset_children(node)
                    self.index[node.uid] = 0
                return status
            self.index[node.uid] += 1
            if (tag == "SequenceWithMemory" and before == IDLE
                    and self.index[node.uid] < len(kids)):
                # "return the execution flow ... to make this interruptible": every node
                # of a BT.CPP tree has the wake-up instance, so this always yields
                self.woken = True
                return RUNNING
        self._reset_children(node)
        self.index[node.uid] = 0
        return FAILURE if fallback else SUCCESS

    def _reactive(self, node: BtNode, sequence: bool) -> int:
        if self.status[node.uid] == IDLE:
            self.running[node.uid] = -1
        self._set(node, RUNNING)
        stop_on = FAILURE if sequence else SUCCESS
        for i, child in enumerate(node.children):
            status = self._execute(child)
            if status == RUNNING:
                for j, other in enumerate(node.children):
                    if j != i:
                        self._halt_child(other)
                if self.running[node.uid] == -1:
                    self.running[node.uid] = i
                return RUNNING
            if status == stop_on:
                self._reset_children(node)
                return status
        self._reset_children(node)
        return SUCCESS if sequence else FAILURE

    def _parallel(self, node: BtNode) -> int:
        kids = node.children
        success_count = int(node.ports.get("success_count", "-1"))
        need = len(kids) if success_count < 0 else success_count
        fail_at = int(node.ports.get("failure_count", "1"))
        self._set(node, RUNNING)
        done = self.done[node.uid]
        for i, child in enumerate(kids):
            if i not in done:
                status = self._execute(child)
                if status in (SUCCESS, FAILURE):
                    done.add(i)
            successes = sum(1 for j in done if self.status[kids[j].uid] == SUCCESS)
            failures = len(done) - successes
            if successes >= need or len(kids) - failures < need or failures == fail_at:
                done.clear()
                self._reset_children(node)
                return SUCCESS if successes >= need else FAILURE
        return RUNNING

    def _decorator(self, node: BtNode) -> int:
        """Inverter, ForceSuccess, ForceFailure; any other decorator passes its child's
        status through the same way."""
        self._set(node, RUNNING)
        child = node.children[0]
        status = self._execute(child)
        if status not in (SUCCESS, FAILURE):
            return status
        self._halt_child(child)
        if node.tag == "Inverter":
            return FAILURE if status == SUCCESS else SUCCESS
        if node.tag == "ForceSuccess":
            return SUCCESS
        if node.tag == "ForceFailure":
            return FAILURE
        return status
