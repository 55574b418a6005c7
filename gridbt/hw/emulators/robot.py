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
from collections.abc import Callable
from typing import Any

import numpy as np

from gridbt.control.kinematics import robot_velocity
from gridbt.hw.emulators.api1_server import Api1Emulator
from gridbt.hw.emulators.ea09_pty import Ea09Emulator
from gridbt.hw.emulators.ioboard import BoardModel, BoardState
from gridbt.hw.emulators.rest_server import RestEmulator
from gridbt.hw.emulators.vapix_server import VapixEmulator
from gridbt.hw.hardware import HardwareConfig, RestCameraConfig, VapixConfig
from gridbt.hw.interfaces import Pose
from gridbt.hw.sim.simulator import Simulator

BASES = ("ea09", "api1", "rest")
SIZES = ("640x480", "480x360", "320x240", "240x180", "160x120")


class SimBridge:
    """The simulator, advanced to the wall-clock time since start on every call."""

    def __init__(self, sim: Simulator, *, hold: bool = False,
                 odometry_start: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 fresh: Callable[[], Simulator] | None = None,
                 on_reset: Callable[[Pose], None] | None = None,
                 new_client_gap_s: float = 1.0) -> None:
        self.sim = sim
        #: a new simulator at the mission's start for the next client (None: the robot
        #: stays where the last run left it); a client is new when the base heard nothing
        #: for `new_client_gap_s` (the board and the REST API know no sessions)
        self.fresh = fresh
        self.on_reset = on_reset
        self.new_client_gap_s = new_client_gap_s
        self._heard = -math.inf
        self.resets = 0
        #: where a Robotino 4's odometry stood at the mission's start (m, m, rad): it counts
        #: from where the robot was switched on, and wraps its heading to [-π, π)
        self.odometry_start = odometry_start
        #: the robot keeps the last set-point however long no new one comes (a board on a
        #: direct serial link); else the simulator's own `body.watchdog_s` stops it
        self.hold = hold
        self._held: tuple[float, float, float] | None = None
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
            while self._held is not None and self.sim.clock.now() < t:
                self.sim.command(*self._held)   # the board repeats it: so does the body
                self.sim.clock.advance_to(min(t, self.sim.clock.now() + 0.05))
            self.sim.clock.advance_to(t)
            return t

    def _touch(self) -> None:
        """The base heard its client: after a silence a new client has come, and gets the
        robot back at the mission's start (when `fresh`)."""
        now = time.monotonic()
        with self._lock:
            gap, self._heard = now - self._heard, now
            reset = (self.fresh is not None and gap > self.new_client_gap_s
                     and math.isfinite(gap) and self.commands > 0)
            if reset:
                assert self.fresh is not None
                self.sim = self.fresh()
                self._wall0 = now
                self._odom0 = self.sim.odometry.pose
                self._held = None
                self.commands = 0
                self.resets += 1
        if reset and self.on_reset is not None:
            self.on_reset(self.sim.true_pose())

    def _command(self, vx: float, vy: float, omega: float) -> None:
        self._touch()
        self.sync()
        with self._lock:
            self.sim.command(vx, vy, omega)
            self.commands += 1
            if self.hold:
                self._held = (vx, vy, omega) if (vx, vy, omega) != (0.0, 0.0, 0.0) else None

    def on_wheels(self, rpm0: float, rpm1: float, rpm2: float) -> None:
        """The board was asked for these motor speeds: command the simulated body."""
        self._command(*robot_velocity(rpm0, rpm1, rpm2))

    def command(self, vx: float, vy: float, omega: float) -> None:
        """A REST omnidrive set-point (m/s, m/s, rad/s): command the simulated body."""
        self._command(vx * 1000.0, vy * 1000.0, math.degrees(omega))

    def sensors(self) -> dict[str, Any]:
        """Bumper, IR voltages and distances, battery, encoder ticks and the odometry a
        Robotino 4 reports ([x, y, rot, vx, vy, omega] in m, rad, m/s, rad/s from start)."""
        self._touch()
        self.sync()
        with self._lock:
            f = self.sim.read()
        o, o0 = f.odometry, self._odom0
        c, s = math.cos(math.radians(-o0.phi_deg)), math.sin(math.radians(-o0.phi_deg))
        dx, dy = o.x - o0.x, o.y - o0.y
        fx, fy = (c * dx - s * dy) / 1000.0, (s * dx + c * dy) / 1000.0  # from the start
        x0, y0, r0 = self.odometry_start
        c0, s0 = math.cos(r0), math.sin(r0)
        rot = r0 + math.radians(o.phi_deg - o0.phi_deg)
        v = f.velocity
        odo = [x0 + c0 * fx - s0 * fy, y0 + s0 * fx + c0 * fy,
               (rot + math.pi) % (2 * math.pi) - math.pi, v.vx / 1000.0, v.vy / 1000.0,
               math.radians(v.omega)]
        return {"bumper": f.bumper, "distances_m": f.distances_m,
                "ir_voltage": f.extra["ir_voltage"], "battery_v": f.battery_v,
                "positions": f.extra["ticks"], "odometry": odo}

    def peek_bumper(self) -> bool:
        """The bumper now, as the robot's own firmware sees it: no client was heard (a
        new client still finds the robot back at the start after a silence)."""
        self.sync()
        with self._lock:
            return bool(self.sim.bumper)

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


def board_version(text: str) -> tuple[int, tuple[int, int, int]]:
    """'411' or '670' (an EA05 board), '1000' (an EA09 writing 1.4.0) or 'MAJOR.MINOR.PATCH'
    (an EA09 writing that version at reply bytes 7-9) → (firmware, version); ValueError
    for anything else."""
    if text in ("411", "670"):
        return int(text), (0, 0, 0)
    if text == "1000":
        return 1000, (1, 4, 0)
    parts = text.split(".")
    if len(parts) == 3 and all(p.isdigit() and int(p) <= 255 for p in parts):
        return 1000, (int(parts[0]), int(parts[1]), int(parts[2]))
    raise ValueError(f"board firmware must be 411, 670, 1000 or an EA09 version like 1.4.0, "
                     f"got {text!r}")


class EmulatedRobot:
    """A base emulator (`ea09` on a pty, `api1` or `rest` on 127.0.0.1) and a camera
    emulator (VAPIX beside ea09/api1, the REST robot's own `/cam0` beside rest), coupled
    to a simulator. The VAPIX camera asks for credentials when a password is given. The
    ea09 board keeps its last set-point on silence, as published, unless `board_stop_ms`;
    the board (ea09, api1) is `board_firmware` (see `board_version`; an EA05 670 unless
    told);
    the rest robot shapes its commands as `controld3` does, at `speed_setting` (None: it
    obeys them as sent), and its
    odometry starts at `odometry_start` (m, m, rad), as if switched on elsewhere. With
    `fresh`, every new client (after a second of silence) finds the robot back at the
    mission's start (`on_reset` hears of it)."""

    def __init__(self, sim: Simulator, *, base: str = "ea09", user: str = "root",
                 password: str | None = None, auth: str = "digest",
                 latency_s: float | None = None, ir_units: str = "volts",
                 board_stop_ms: float | None = None, board_firmware: str = "670",
                 speed_setting: str | None = "normal",
                 odometry_start: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 fresh: Callable[[], Simulator] | None = None,
                 on_reset: Callable[[Pose], None] | None = None) -> None:
        if base not in BASES:
            raise ValueError(f"base must be one of {', '.join(BASES)}, got {base!r}")
        self.kind = base
        self.bridge = SimBridge(sim, hold=base == "ea09" and board_stop_ms is None,
                                odometry_start=odometry_start, fresh=fresh, on_reset=on_reset)
        self.board: Ea09Emulator | None = None
        self.api1: Api1Emulator | None = None
        self.rest: RestEmulator | None = None
        self.camera: VapixEmulator | None = None
        b = self.bridge
        firmware, version = board_version(board_firmware)
        if base == "ea09":
            self.board = Ea09Emulator(on_wheels=b.on_wheels, sensors=b.sensors,
                                      board_stop_ms=board_stop_ms, firmware=firmware,
                                      version=version)
        elif base == "api1":
            self.api1 = Api1Emulator(
                BoardModel(BoardState(firmware=firmware, version=version),
                           on_wheels=b.on_wheels, sensors=b.sensors),
                info_text=f"firmware: {firmware}")
        else:
            self.rest = RestEmulator(b, ir_units=ir_units, speed_setting=speed_setting)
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
