"""A whole emulated robot: one base emulator and one camera emulator on gridbt's simulator.

`SimBridge` runs the simulator in step with the wall clock and feeds the emulators: motor
speeds or velocities drive the simulated body; bumper, IR sensors, battery, encoders and
odometry are read from it; the camera renders what the simulated camera sees now.
`EmulatedRobot` is what `gridbt hw emulate --base ea09|api1|rest` runs.
"""

from __future__ import annotations

import json
import math
import shlex
import threading
import time
from typing import Any

import numpy as np

from gridbt.control.kinematics import robot_velocity
from gridbt.hw.emulators.api1_server import Api1Emulator
from gridbt.hw.emulators.ea09_pty import Ea09Emulator
from gridbt.hw.emulators.ioboard import BoardModel
from gridbt.hw.emulators.rest_server import RestEmulator
from gridbt.hw.emulators.vapix_server import VapixEmulator
from gridbt.hw.hardware import HardwareConfig, RestCameraConfig, VapixConfig
from gridbt.hw.sim.simulator import Simulator

BASES = ("ea09", "api1", "rest")
SIZES = ("640x480", "480x360", "320x240", "240x180", "160x120")


class SimBridge:
    """The simulator, advanced to the wall-clock time since start on every call."""

    def __init__(self, sim: Simulator) -> None:
        self.sim = sim
        self._lock = threading.Lock()
        self._wall0 = time.monotonic()
        self._rng = np.random.default_rng(sim.config.seed)
        self._frames = 0
        self._odom0 = sim.odometry.pose
        self.commands = 0

    def sync(self) -> float:
        """Advance the simulation to the wall-clock time since start; returns it."""
        with self._lock:
            t = time.monotonic() - self._wall0
            self.sim.clock.advance_to(t)
            return t

    def _command(self, vx: float, vy: float, omega: float) -> None:
        self.sync()
        with self._lock:
            self.sim.command(vx, vy, omega)
            self.commands += 1

    def on_wheels(self, rpm0: float, rpm1: float, rpm2: float) -> None:
        """The board was asked for these motor speeds: command the simulated body."""
        self._command(*robot_velocity(rpm0, rpm1, rpm2))

    def command(self, vx: float, vy: float, omega: float) -> None:
        """A REST omnidrive set-point (m/s, m/s, rad/s): command the simulated body."""
        self._command(vx * 1000.0, vy * 1000.0, math.degrees(omega))

    def sensors(self) -> dict[str, Any]:
        """Bumper, IR voltages and distances, battery, encoder ticks and the odometry a
        Robotino 4 reports ([x, y, rot, vx, vy, omega] in m, rad, m/s, rad/s from start)."""
        self.sync()
        with self._lock:
            f = self.sim.read()
        o, o0 = f.odometry, self._odom0
        c, s = math.cos(math.radians(-o0.phi_deg)), math.sin(math.radians(-o0.phi_deg))
        dx, dy = o.x - o0.x, o.y - o0.y
        v = f.velocity
        odo = [(c * dx - s * dy) / 1000.0, (s * dx + c * dy) / 1000.0,
               math.radians(o.phi_deg - o0.phi_deg), v.vx / 1000.0, v.vy / 1000.0,
               math.radians(v.omega)]
        return {"bumper": f.bumper, "distances_m": f.distances_m,
                "ir_voltage": f.extra["ir_voltage"], "battery_v": f.battery_v,
                "positions": f.extra["ticks"], "odometry": odo}

    def frame(self) -> np.ndarray:
        """The simulated camera's view from the robot's true pose now (with the sim's faults)."""
        self.sync()
        with self._lock:
            t, pose = self.sim.clock.now(), self.sim.true_pose()
            self._frames += 1
            k = self._frames
        return self.sim.camera.render_at(t, pose, k)

    def latency_s(self) -> float:
        """A capture latency like the simulated camera's (typical ± jitter, rare spikes)."""
        c = self.sim.config.camera
        with self._lock:
            spike = self._rng.random() < c.spike_prob
            jitter = self._rng.uniform(-c.jitter_ms, c.jitter_ms)
        return max(0.0, (c.spike_ms if spike else c.latency_ms) + jitter) / 1000.0


class EmulatedRobot:
    """A base emulator (`ea09` on a pty, `api1` or `rest` on 127.0.0.1) and a camera
    emulator (VAPIX beside ea09/api1, the REST robot's own `/cam0` beside rest), coupled
    to a simulator. The VAPIX camera asks for credentials when a password is given."""

    def __init__(self, sim: Simulator, *, base: str = "ea09", user: str = "root",
                 password: str | None = None, auth: str = "digest",
                 latency_s: float | None = None, ir_units: str = "volts") -> None:
        if base not in BASES:
            raise ValueError(f"base must be one of {', '.join(BASES)}, got {base!r}")
        self.kind = base
        self.bridge = SimBridge(sim)
        self.board: Ea09Emulator | None = None
        self.api1: Api1Emulator | None = None
        self.rest: RestEmulator | None = None
        self.camera: VapixEmulator | None = None
        b = self.bridge
        if base == "ea09":
            self.board = Ea09Emulator(on_wheels=b.on_wheels, sensors=b.sensors)
        elif base == "api1":
            self.api1 = Api1Emulator(BoardModel(on_wheels=b.on_wheels, sensors=b.sensors))
        else:
            self.rest = RestEmulator(b, ir_units=ir_units)
        if base != "rest":
            w, h = sim.camera_model.resolution
            try:
                self.camera = VapixEmulator(
                    user=user, password=password,
                    auth=auth if password is not None else "none",
                    resolutions=tuple(dict.fromkeys((f"{w}x{h}", *SIZES))),
                    frame_source=b.frame,
                    latency_s=b.latency_s if latency_s is None else latency_s)
            except BaseException:
                self._close_base()
                raise

    @property
    def model(self) -> BoardModel | None:
        """The board model behind an ea09 or api1 emulator (its requests, its state)."""
        if self.board is not None:
            return self.board.model
        return self.api1.model if self.api1 is not None else None

    def base_section(self) -> dict[str, Any]:
        """The `hardware.base` keys that point at this emulator."""
        if self.board is not None:
            return {"driver": "ea09", "port": self.board.port}
        if self.api1 is not None:
            return {"driver": "api1", "host": self.api1.host, "port": self.api1.port}
        assert self.rest is not None
        return {"driver": "rest", "url": self.rest.url}

    def camera_section(self) -> dict[str, Any]:
        """The `hardware.camera` keys that point at this emulator's camera."""
        if self.camera is not None:
            return {"driver": "vapix", "url": self.camera.url}
        return {"driver": "rest"}

    def overrides(self, hardware: HardwareConfig | None = None) -> list[str]:
        """`--set` values that point a mission (with this `hardware:` section) here: single
        keys where the mission already names the same driver, whole sections otherwise."""
        out = ["robot=robotino"]
        base, cam = self.base_section(), self.camera_section()
        mine = getattr(hardware, "base", None)
        if mine is not None and mine.driver == base["driver"]:
            out += [f"hardware.base.{k}={v}" for k, v in base.items() if k != "driver"]
        else:
            out.append("hardware.base=" + _flow(base))
        theirs = getattr(hardware, "camera", None)
        if isinstance(theirs, VapixConfig) and cam["driver"] == "vapix":
            out.append(f"hardware.camera.url={cam['url']}")
        elif isinstance(theirs, RestCameraConfig) and cam["driver"] == "rest":
            if theirs.url is not None:
                out.append(f"hardware.camera.url={base['url']}")
        else:
            out.append("hardware.camera=" + _flow(cam))
        return out

    def set_flags(self, hardware: HardwareConfig | None = None) -> str:
        """The overrides as shell-quoted `--set` flags."""
        return " ".join(f"--set {shlex.quote(s)}" for s in self.overrides(hardware))

    def start(self) -> EmulatedRobot:
        """Start both emulators."""
        for part in (self.board, self.api1, self.rest, self.camera):
            if part is not None:
                part.start()
        return self

    def _close_base(self) -> None:
        for part in (self.board, self.api1, self.rest):
            if part is not None:
                part.close()

    def close(self) -> None:
        """Stop both emulators."""
        try:
            if self.camera is not None:
                self.camera.close()
        finally:
            self._close_base()

    def __enter__(self) -> EmulatedRobot:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()


def _flow(section: dict[str, Any]) -> str:
    """{driver: "api1", host: "127.0.0.1", port: 5000} (a YAML flow mapping)."""
    return "{" + ", ".join(f"{k}: {json.dumps(v)}" for k, v in section.items()) + "}"
