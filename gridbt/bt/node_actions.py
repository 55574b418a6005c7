"""The built-in node actions: `wait`, `snapshot`, `signal` (mission file: `behaviours.at_nodes`).

Each is a plugin like any other (`Class(name=..., **args)`, a `Config` for its args) and
each survives a pause: interrupted, it keeps what it has done and carries on when ticked
again (a wait of 2 s paused after 1.2 s waits 0.8 s more).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from py_trees.common import Access, Status

from gridbt.bt.context import FRAME, OUTCOME, RobotBehaviour
from gridbt.config.schema import doc
from gridbt.errors import ConfigError, HardwareError
from gridbt.hw.interfaces import DigitalOutputs, Frame

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


class Wait(RobotBehaviour):
    """Wait 2 s — stand still for `seconds` (only running time counts: a pause resumes it)."""

    name_format = "Wait {seconds:g} s"

    @dataclass(frozen=True)
    class Config:
        """`args` of `wait`."""

        seconds: float = doc("how long to stand still, s", ge=0)

    def __init__(self, name: str = "Wait", seconds: float = 1.0) -> None:
        super().__init__(name)
        self.seconds = float(seconds)
        self._waited = 0.0               # running time before the latest (re)start
        self._since: float | None = None

    def elapsed_s(self) -> float:
        """Waited so far, s."""
        if self._since is None:
            return self._waited
        return self._waited + self.context.clock.now() - self._since

    def initialise(self) -> None:
        self._since = self.context.clock.now()
        self.context.event("wait resumed" if self._waited else "wait started",
                           action=self.name, seconds=self.seconds,
                           remaining_s=round(self.seconds - self._waited, 3))

    def update(self) -> Status:
        self.context.stop()
        elapsed = self.elapsed_s()
        if elapsed >= self.seconds:
            self.context.event("wait done", action=self.name, waited_s=round(elapsed, 3))
            return Status.SUCCESS
        self.feedback_message = f"{elapsed:.1f} of {self.seconds:g} s"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self._since is None or not self.has_context:
            return
        if new_status == Status.SUCCESS:
            self._waited = 0.0
        else:  # interrupted (a pause, a guard): keep what was waited
            self._waited += self.context.clock.now() - self._since
        self._since = None


class Snapshot(RobotBehaviour):
    """Snapshot h.png — save the first camera frame captured after arriving (within
    `max_wait_s`; else the latest one) to `path` (.png, .jpg or .bmp)."""

    name_format = "Snapshot {path}"

    @dataclass(frozen=True)
    class Config:
        """`args` of `snapshot`."""

        path: str = doc("image file to write (.png, .jpg, .bmp), relative to the working "
                        "directory; its folder must exist")
        max_wait_s: float = doc("wait at most this long for a frame captured at the node, s",
                                1.0, ge=0)

        def __post_init__(self) -> None:
            p = Path(self.path)
            if p.suffix.lower() not in IMAGE_SUFFIXES:
                raise ConfigError("path", f"{self.path!r}: use .png, .jpg or .bmp")
            if not p.resolve().parent.is_dir():
                raise ConfigError("path", f"{self.path!r}: folder {p.resolve().parent} "
                                  "does not exist")

    def __init__(self, name: str = "Snapshot", path: str = "snapshot.png",
                 max_wait_s: float = 1.0) -> None:
        super().__init__(name)
        self.path = path
        self.max_wait_s = float(max_wait_s)
        self._since: float | None = None
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(FRAME, access=Access.READ)
        self.bb.register_key(OUTCOME, access=Access.WRITE)

    def initialise(self) -> None:
        if self._since is None:
            self._since = self.context.clock.now()

    def update(self) -> Status:
        import cv2

        assert self._since is not None
        frame: Frame | None = FRAME.read(self.bb)
        now = self.context.clock.now()
        fresh = frame is not None and frame.stamp >= self._since
        if not fresh and now - self._since < self.max_wait_s:
            self.feedback_message = "waiting for a frame taken here"
            return Status.RUNNING
        if frame is None:
            return self._fail("no camera frame")
        try:
            ok = bool(cv2.imwrite(self.path, frame.image))
        except cv2.error as exc:
            ok, why = False, str(exc).strip().splitlines()[-1]
        else:
            why = "cannot write"
        if not ok:
            return self._fail(f"{self.path}: {why}")
        self.context.event("snapshot", action=self.name, path=self.path,
                           frame_stamp=round(frame.stamp, 3), fresh=fresh)
        self._since = None
        return Status.SUCCESS

    def _fail(self, why: str) -> Status:
        self.context.stop()
        OUTCOME.read(self.bb).set(f"{self.name} failed", why)
        self.feedback_message = why
        self._since = None
        return Status.FAILURE


class Signal(RobotBehaviour):
    """Signal output 3 — pulse digital output `output` of the robot for `pulse_s` (the
    simulator logs it); interrupted, the output goes off and the rest of the pulse follows
    on resume."""

    name_format = "Signal output {output}"

    @dataclass(frozen=True)
    class Config:
        """`args` of `signal`."""

        output: int = doc("digital output of the I/O board, 0-7", ge=0, le=7)
        pulse_s: float = doc("how long the output stays on, s", 0.5, gt=0)

    def __init__(self, name: str = "Signal", output: int = 0, pulse_s: float = 0.5) -> None:
        super().__init__(name)
        self.output = int(output)
        self.pulse_s = float(pulse_s)
        self._on_for = 0.0
        self._since: float | None = None

    def _outputs(self) -> DigitalOutputs:
        base = self.context.base
        if not isinstance(base, DigitalOutputs):
            raise HardwareError(f"{self.name}: the robot's base ({type(base).__name__}) has "
                                "no digital outputs")
        return base

    def initialise(self) -> None:
        self._outputs().set_output(self.output, True)
        self._since = self.context.clock.now()
        self.context.event("signal", action=self.name, output=self.output, on=True)

    def update(self) -> Status:
        assert self._since is not None
        if self._on_for + self.context.clock.now() - self._since >= self.pulse_s:
            self._off()
            self._on_for = 0.0
            return Status.SUCCESS
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self._since is not None and self.has_context:
            self._on_for += self.context.clock.now() - self._since
            self._off()

    def _off(self) -> None:
        if self._since is None:
            return
        self._outputs().set_output(self.output, False)
        self._since = None
        self.context.event("signal", action=self.name, output=self.output, on=False)
