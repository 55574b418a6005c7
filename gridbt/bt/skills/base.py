"""What FollowLine and Turn share: the blackboard keys, the done-bookkeeping, the line watcher.

Progress lives on the blackboard (NavState), not in the Route sequence: a guard or a pause
interrupts the Route (py_trees resets a stopped sequence), and on resume every skill
whose motion is already done succeeds at once, so the route continues where it stopped.
Every Route member is a Skill with its own index in the route's motions (the tree
builder checks this).
"""

from __future__ import annotations

from py_trees.common import Access, Status

from gridbt.bt.context import FRAME, LINE, NAV, OUTCOME, SENSORS, ReadsNav, RobotBehaviour
from gridbt.hw.interfaces import Frame
from gridbt.perception.camera import CameraModel
from gridbt.perception.detector import detect_line
from gridbt.perception.observation import LineObservation, VisionConfig


class LineWatcher:
    """The tape detector run once per new camera frame.

    With `track` each look-ahead row searches near the column where it last saw the tape
    (so a crossing or a second tape in view does not make it jump); `reset()` forgets it.
    """

    def __init__(self, vision: VisionConfig | None = None, track: bool = True) -> None:
        self.vision = vision
        self.track = track
        self._last_seq: int | None = None
        self._prev_u: tuple[float, float] | None = None

    def reset(self) -> None:
        """Forget the last frame and the tape's last columns."""
        self._last_seq = None
        self._prev_u = None

    def see(self, frame: Frame | None, camera: CameraModel | None) -> LineObservation | None:
        """The observation of `frame` when it is new, else None."""
        if frame is None or frame.seq == self._last_seq:
            return None
        self._last_seq = frame.seq
        obs = detect_line(frame.image, camera, self.vision,
                          prev_u=self._prev_u if self.track else None, stamp=frame.stamp)
        if self.track and not obs.lost and len(obs.points_px) >= 2:
            self._prev_u = (float(obs.points_px[0][0]), float(obs.points_px[1][0]))
        return obs


class RouteStep:
    """What every member of the Route is: a step with its own `index` in the route, done
    once (its index goes to `NavState.done`) and, after a pause, skipped once done.

    A Route member that is not a RouteStep would run again whenever a pause or a guard
    interrupts the route (py_trees restarts an interrupted sequence from its first child);
    `gridbt.bt.tree.Route` refuses one.
    """

    index: int


class Skill(RouteStep, ReadsNav, RobotBehaviour):
    """A long-running motion of the route with index `index` in its motion list."""

    def __init__(self, name: str, index: int, vision: VisionConfig | None = None,
                 track_line: bool = True) -> None:
        super().__init__(name)
        self.index = index
        self.watcher = LineWatcher(vision, track_line)
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(SENSORS, access=Access.READ)
        self.bb.register_key(FRAME, access=Access.READ)
        self.bb.register_key(LINE, access=Access.WRITE)
        self.bb.register_key(NAV, access=Access.WRITE)
        self.bb.register_key(OUTCOME, access=Access.WRITE)
        self._skip = False

    def observe_line(self) -> LineObservation | None:
        """Run the detector on this tick's frame if it is new; the observation goes to the
        blackboard (`line`) for the trace, the display and the other behaviours."""
        obs = self.watcher.see(self.bb.get(FRAME), self.context.camera_model)
        if obs is not None:
            self.bb.set(LINE, obs)
        return obs

    def initialise(self) -> None:
        self._skip = self.index in self.nav.done
        if not self._skip:
            self.start()

    def update(self) -> Status:
        if self._skip:
            return Status.SUCCESS
        return self.step()

    def terminate(self, new_status: Status) -> None:
        if self._skip or not self.has_context:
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
