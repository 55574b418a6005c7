"""FollowLine: follow the tape along one edge until it is done; bounded lost-line recovery."""

from __future__ import annotations

from py_trees.common import Status

from gridbt.behaviours.config import GuardsConfig
from gridbt.control import ControlConfig, EdgeProgress, LineFollower, OdometryHistory
from gridbt.observation import VisionConfig
from gridbt.skills.base import Skill


class FollowLine(Skill):
    """Follow line A→D — camera → detect_line → pure pursuit → set_velocity, until the edge is done.

    A lost line first coasts on the last tracked line (latency-compensated), then stops and
    sweeps slowly left and right to re-acquire the tape; still lost after
    `guards.recovery_s` → FAILURE "line lost". After a pause the edge continues with what
    remains (the progress is kept in this skill and on the blackboard).
    """

    def __init__(self, index: int, edge: tuple[str, str], length_mm: float,
                 control: ControlConfig, guards: GuardsConfig,
                 vision: VisionConfig | None = None, name: str | None = None) -> None:
        super().__init__(name or f"Follow line {edge[0]}→{edge[1]}", index, vision)
        self.edge = edge
        self.length_mm = length_mm
        self.control = control
        self.guards = guards
        self.history = OdometryHistory(control.history_s)
        self.follower = LineFollower(control, self.history)
        self.progress = EdgeProgress(length_mm, control, self.history)
        self._started = False
        self._lost_since: float | None = None
        self._sweep_start: float | None = None
        self._interrupted_at: float | None = None

    def start(self) -> None:
        odom = self.sensors.odometry
        now = self.context.clock.now()
        if not self._started:
            self._started = True
            self.progress.start(odom)
            self.context.event("edge started", edge=list(self.edge))
            self.follower.reset(odom, now)
            self._lost_since = None
            self._sweep_start = None
        else:
            # resume from where the robot stands (a pause, an obstacle that cleared): the
            # distance done, the relocalised end, the tracked line (held on odometry, so it
            # is still where the tape is) and the end-zone state stay; only the speeds start
            # from rest. A loss or a sweep in progress goes on where it was, the time
            # interrupted not counted.
            self.progress.resume(odom)
            self.context.event("edge resumed", edge=list(self.edge),
                               remaining_mm=round(self.progress.remaining_mm, 1))
            self.follower.reset(odom, now, keep_line=True)
            away = 0.0 if self._interrupted_at is None else max(0.0, now - self._interrupted_at)
            if self._lost_since is not None:
                self._lost_since += away
            if self._sweep_start is not None:
                self._sweep_start += away
        self._interrupted_at = None
        nav = self.nav
        nav.edge = self.edge
        nav.last_node = self.edge[0]

    def step(self) -> Status:
        odom = self.sensors.odometry
        now = self.context.clock.now()
        obs = self.observe_line()
        stamp = obs.stamp if obs is not None else None
        # Once the look-ahead rows reach past the end node (a border edge's tape ends there)
        # a lost line is expected: the follower holds the last line on odometry.
        if obs is not None and stamp is not None and not (obs.lost and self.follower.in_end_zone):
            if obs.lost:
                if self._lost_since is None:
                    self._lost_since = now
                    self.context.event("line lost", reason=obs.reason)
            else:
                self.follower.observe(obs, stamp)
                if self._lost_since is not None:
                    self.context.event("line found",
                                       after_s=round(now - self._lost_since, 2))
                    if self._sweep_start is not None:
                        self.follower.reset(odom, now, keep_line=True)
                self._lost_since = None
                self._sweep_start = None
        # a frame without the followed line may still show the crossing tape at the node
        remaining, done = self.progress.update(odom, obs, stamp)
        self.nav.edge_travelled_mm = self.progress.travelled_mm
        if done:
            self.context.stop()
            return Status.SUCCESS
        if self._lost_since is not None:
            lost_for = now - self._lost_since
            if lost_for >= self.guards.line_lost_s + self.guards.recovery_s:
                return self.fail("line lost", f"no tape on {self.edge[0]}→{self.edge[1]} for "
                                 f"{lost_for:.1f} s after a recovery sweep")
            if lost_for >= self.guards.line_lost_s:
                return self._sweep(now)
        cmd = self.follower.command(odom, now, remaining)
        self.context.command(cmd.vx, cmd.vy, cmd.omega)
        return Status.RUNNING

    def _sweep(self, now: float) -> Status:
        """Recovery: stand still and turn slowly left and right of the heading at the loss."""
        if self._sweep_start is None:
            self._sweep_start = now
            self.context.event("recovery sweep")
        amp = self.guards.recovery_sweep_deg
        rate = min(self.control.turn_speed_deg_s, 30.0)
        period = 4.0 * amp / rate
        phase = ((now - self._sweep_start) / period) % 1.0
        # triangle: 0→+amp→0→−amp→0 as phase goes 0→1; omega is its derivative
        omega = rate if phase < 0.25 or phase >= 0.75 else -rate
        self.context.command(0.0, 0.0, omega)
        return Status.RUNNING

    def finish(self) -> None:
        nav = self.nav
        nav.node = self.edge[1]
        nav.edge = None
        nav.edge_travelled_mm = 0.0
        self.context.event("edge done", edge=list(self.edge),
                           relocalised=len(self.progress.crossings))

    def interrupted(self, new_status: Status) -> None:
        self.context.stop()
        self._interrupted_at = self.context.clock.now()
        if self._started:
            self.nav.edge_travelled_mm = self.progress.travelled_mm
