"""`gridbt hw check --wheels` on a Robotino 4 (REST): the REST API reports no wheels, so the
robot is driven through three body motions (forward, sideways to the left, rotating
counter-clockwise) and the robot's own odometry velocity is compared with each command.

A check that can fail: a sign error (the robot goes the other way), a scale error (it
goes faster or slower than asked), or a speed setting other than normal (REC's
`controld3` scales every command by 0.75, 0.5 or 0.25: `hw check` names it) is exit 1.
The robot's ramp (0.4 m/s², 180 deg/s²) is waited out: only the second half of each
motion is judged.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

from gridbt.hw.factory import open_base
from gridbt.hw.hardware import BaseConfig
from gridbt.hw.interfaces import Pose
from gridbt.hw.shaping import SPEED_SETTINGS

#: (name, command vx mm/s, vy mm/s, omega deg/s, which axis is judged)
MOTIONS = (("forward", 100.0, 0.0, 0.0, 0), ("sideways", 0.0, 100.0, 0.0, 1),
           ("rotate", 0.0, 0.0, 30.0, 2))
#: a measured speed within this fraction of the command agrees
TOLERANCE = 0.15


@dataclass
class MotionResult:
    """One body motion: the command and what the robot's odometry measured."""

    motion: str
    command: float          # mm/s or deg/s on the judged axis
    measured: float         # the median of the second half, same units
    cross: float            # the largest speed on the other axes, relative to the command
    stopped: str | None = None

    @property
    def ratio(self) -> float:
        """measured / command."""
        return self.measured / self.command if self.command else 0.0

    @property
    def verdict(self) -> str:
        """'agrees', or what is wrong: sign, speed setting, scale, cross-talk."""
        r = self.ratio
        if r <= 0.05:
            return "wrong sign" if r < -0.05 else "no motion"
        if abs(r - 1.0) <= TOLERANCE:
            return "agrees" if self.cross <= 0.3 else "moves on another axis too"
        for name, k in SPEED_SETTINGS.items():
            if name != "normal" and abs(r - k) <= TOLERANCE * k:
                return f"speed setting looks like {name} ({k:g})"
        return f"scale {r:.2f}"

    @property
    def ok(self) -> bool:
        """The motion agrees with the command."""
        return self.verdict == "agrees" and self.stopped is None

    def to_json(self) -> dict[str, object]:
        """Plain data for --json."""
        return {**asdict(self), "ratio": round(self.ratio, 3), "verdict": self.verdict,
                "ok": self.ok}


def check_motions(cfg: BaseConfig, start_pose: Pose | None = None, *, seconds: float = 1.5,
                  settle_s: float = 0.5, should_stop: Callable[[], bool] = lambda: False
                  ) -> list[MotionResult]:
    """Drive each body motion for `seconds` (the bumper or `should_stop()` ends it), judge
    it against the robot's odometry velocity. Always stops."""
    base = open_base(cfg, start_pose)
    out: list[MotionResult] = []
    try:
        for name, vx, vy, w, axis in MOTIONS:
            cmd = (vx, vy, w)
            seen: list[tuple[float, float, float]] = []
            stopped = None
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                base.set_velocity(vx, vy, w)
                f = base.read()
                stopped = "bumper" if f.bumper else ("key" if should_stop() else None)
                if stopped:
                    break
                seen.append((f.velocity.vx, f.velocity.vy, f.velocity.omega))
                time.sleep(0.02)
            base.stop()
            half = seen[len(seen) // 2:] or [(0.0, 0.0, 0.0)]
            measured = [statistics.median(v[k] for v in half) for k in range(3)]
            cross = max(abs(measured[k]) / max(abs(cmd[axis]), 1e-9)
                        * (1.0 if axis < 2 or k == 2 else 0.0) for k in range(3) if k != axis)
            if axis == 2:   # a turn: lateral speeds against the turn's rim speed are noise
                cross = 0.0
            out.append(MotionResult(name, cmd[axis], float(measured[axis]), float(cross),
                                    stopped))
            time.sleep(settle_s)
            if stopped:
                break
    finally:
        base.stop()
        base.close()
    return out
