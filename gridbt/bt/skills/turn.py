"""Turn: rotate in place by 90° or 180° on odometry, then align to the tape seen ahead."""

from __future__ import annotations

import math

from py_trees.common import Status

from gridbt.bt.skills.base import Skill
from gridbt.control.config import ControlConfig
from gridbt.control.geometry import fit_line, observation_points, wrap_deg
from gridbt.control.turns import TurnController
from gridbt.perception.observation import VisionConfig
from gridbt.world.motions import TURN_DEG

#: a line seen in a turn is the tape after it within this of the turn's aim, deg (the tape
#: left behind is 90° off; a frame delay 230 ms wrong puts the one ahead ~40° off)
AIM_DEG = 45.0


class Turn(Skill):
    """Turn right at G — a trapezoidal rotation in place, then alignment on the tape."""

    def __init__(self, index: int, kind: str, node: str, heading_after: float,
                 control: ControlConfig, vision: VisionConfig | None = None,
                 name: str | None = None) -> None:
        # no column tracking: the tape ahead after the turn is not the one seen before it
        super().__init__(name or f"Turn {kind} at {node}", index, vision, track_line=False)
        self.kind = kind
        self.node = node
        self.heading_after = heading_after
        self.control = control
        self.turn = TurnController(TURN_DEG[kind], control)
        self._started = False
        self._aim_deg: float | None = None

    def start(self) -> None:
        odom = self.sensors.odometry
        now = self.context.clock.now()
        if not self._started:
            self._started = True
            if self.context.frame_delay is not None:
                self.context.frame_delay.new_segment()   # the tape after it is another
            self.turn.start(odom, now, self._target())
            self._aim_deg = odom.phi_deg + self.turn.angle_deg   # the tape after it
            self.context.event("turn started", turn=self.kind, node=self.node,
                               target=self.turn.target_source,
                               angle_deg=round(self.turn.angle_deg, 2))
        else:
            self.turn.resume(odom, now)
            self.context.event("turn resumed", turn=self.kind,
                               remaining_deg=round(self.turn.remaining_deg, 1))

    def _target(self) -> float | None:
        """The tape to end on, as seen on the way to this node (odometry frame): the
        crossing for a left or right turn, the tape arrived on for a U-turn."""
        arrival = self.nav.arrival
        if arrival is None or arrival.node != self.node:
            return None
        if self.kind == "U":
            return None if arrival.line_heading_deg is None else arrival.line_heading_deg + 180.0
        return arrival.crossing_heading_deg

    def step(self) -> Status:
        odom = self.sensors.odometry
        now = self.context.clock.now()
        obs = self.observe_line()
        timing = self.context.frame_delay
        if timing is not None:
            timing.note_odometry(now, odom)
        if obs is not None and obs.stamp is not None:
            self.turn.observe(obs, obs.stamp)
            pts = observation_points(obs)
            then = self.turn.history.at(timing.exposed_at(obs.stamp)) \
                if timing is not None else None
            if timing is not None and pts is not None and then is not None \
                    and self._aim_deg is not None:
                # the tape ahead as the turn ends: its direction moves at the turn's rate
                # in the image, the strongest measure of the frame delay there is; not the
                # tape left behind (a frame exposed before the turn, arriving in it)
                c, d = fit_line(pts)
                seen = then.phi_deg + math.degrees(math.atan2(d[1], d[0]))
                if abs(wrap_deg(seen - self._aim_deg)) <= AIM_DEG:
                    timing.note_line(obs.stamp, now, c, d)
        cmd, done = self.turn.command(odom, now)
        if done:
            self.context.stop()
            return Status.SUCCESS
        self.context.command(cmd.vx, cmd.vy, cmd.omega)
        return Status.RUNNING

    def finish(self) -> None:
        self.nav.heading = self.heading_after
        self.context.event("turn done", turn=self.kind, node=self.node,
                           heading_deg=self.heading_after, aligned=self.turn.aligned,
                           target=self.turn.target_source)
