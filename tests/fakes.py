"""Fakes for behaviour and executive tests: a scripted base, a camera, a manual clock."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from gridbt.hw.interfaces import Frame, Pose, SensorFrame, Velocity


class FakeClock:
    """A clock that only moves when told to."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        self.t = max(self.t, t)


@dataclass
class FakeBase:
    """Records every command; sensors are whatever the test sets."""

    clock: FakeClock
    bumper: bool = False
    battery_v: float = 24.0
    pose: Pose = field(default_factory=Pose)
    distances_m: tuple[float, ...] = (0.41,) * 9
    commands: list[tuple[float, float, float, float]] = field(default_factory=list)
    fail_read: Exception | None = None
    closed: bool = False

    def read(self) -> SensorFrame:
        if self.fail_read is not None:
            raise self.fail_read
        return SensorFrame(stamp=self.clock.now(), odometry=self.pose, velocity=Velocity(),
                           bumper=self.bumper, distances_m=self.distances_m,
                           battery_v=self.battery_v)

    def set_velocity(self, vx: float, vy: float, omega: float) -> None:
        self.commands.append((self.clock.now(), vx, vy, omega))

    def stop(self) -> None:
        self.commands.append((self.clock.now(), 0.0, 0.0, 0.0))

    def close(self) -> None:
        self.closed = True

    @property
    def last(self) -> tuple[float, float, float]:
        return self.commands[-1][1:] if self.commands else (0.0, 0.0, 0.0)

    def moved(self, pose: Pose) -> None:
        self.pose = replace(pose)


class FakeCamera:
    """Returns a fixed image as a new frame each grab."""

    def __init__(self, clock: FakeClock, image: np.ndarray | None = None) -> None:
        self.clock = clock
        self.image = image if image is not None else np.zeros((120, 160, 3), np.uint8)
        self.seq = 0

    def grab(self) -> Frame:
        self.seq += 1
        return Frame(self.image, self.clock.now(), self.seq)

    def close(self) -> None:
        pass


class KinematicBase(FakeBase):
    """A FakeBase whose pose follows the commanded velocity exactly as the clock advances."""

    def advance(self, dt: float) -> None:
        import math

        from gridbt.kinematics import integrate_pose

        _, vx, vy, w = self.commands[-1] if self.commands else (0, 0.0, 0.0, 0.0)
        steps = max(1, int(dt / 0.005))
        for _ in range(steps):
            h = dt / steps
            self.pose = integrate_pose(self.pose, vx * h, vy * h, w * h)
        self.clock.t += dt
        assert math.isfinite(self.pose.x)


class RenderCamera:
    """Renders the tape as seen from the base's current pose (no latency)."""

    def __init__(self, base: FakeBase, camera_model, segments, covered: bool = False) -> None:
        self.base = base
        self.model = camera_model
        self.segments = np.asarray(segments, dtype=float)
        self.covered = covered
        self.seq = 0

    def grab(self) -> Frame:
        from gridbt.render import render_view

        self.seq += 1
        image = render_view(self.model, self.base.pose, None, self.segments, covered=self.covered)
        return Frame(image, self.base.clock.now(), self.seq)

    def close(self) -> None:
        pass
