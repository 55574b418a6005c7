"""Turn: rotate in place by 90° or 180° on odometry, then align to the tape seen ahead."""

from __future__ import annotations

from typing import Any

from py_trees.common import Status

from gridbt.control import ControlConfig, TurnController
from gridbt.skills.base import Skill
from gridbt.vision import detect_line

ANGLES = {"L": 90.0, "R": -90.0, "U": 180.0}


class Turn(Skill):
    """Turn right at G — a trapezoidal rotation in place, then alignment on the tape."""

    def __init__(self, index: int, kind: str, node: str, heading_after: float,
                 control: ControlConfig, vision: Any = None, name: str | None = None) -> None:
        super().__init__(name or f"Turn {kind} at {node}", index)
        self.kind = kind
        self.node = node
        self.heading_after = heading_after
        self.control = control
        self.vision = vision
        self.turn: TurnController | None = None
        self._last_seq: int | None = None

    def start(self) -> None:
        odom = self.bb.get("sensors").odometry
        now = self.context.clock.now()
        if self.turn is None:
            self.turn = TurnController(ANGLES[self.kind], self.control)
            self.turn.start(odom, now)
            self.context.event("turn started", turn=self.kind, node=self.node)
        else:
            self.turn.resume(odom, now)
            self.context.event("turn resumed", turn=self.kind,
                               remaining_deg=round(self.turn.remaining_deg, 1))

    def step(self) -> Status:
        odom = self.bb.get("sensors").odometry
        now = self.context.clock.now()
        frame = self.bb.get("frame")
        if frame is not None and frame.seq != self._last_seq:
            self._last_seq = frame.seq
            obs = detect_line(frame.image, self.context.camera_model, self.vision,
                              stamp=frame.stamp)
            self.context.observation = obs
            self.turn.observe(obs, frame.stamp)
        cmd, done = self.turn.command(odom, now)
        if done:
            self.context.stop()
            return Status.SUCCESS
        self.context.command(cmd.vx, cmd.vy, cmd.omega)
        return Status.RUNNING

    def finish(self) -> None:
        self.nav.heading = self.heading_after
        self.context.event("turn done", turn=self.kind, node=self.node,
                           aligned=self.turn.aligned if self.turn else None)
