"""A Robotino 4's REST API on 127.0.0.1 (JSON over HTTP/1.1, kept alive).

Written from the API's description: `POST|PUT /data/omnidrive` with `[vx, vy, omega]`
(m/s, m/s, rad/s), which must come again within 200 ms or the robot stops;
`GET /data/bumper` → `{"value": bool}`, `/data/distancesensorarray` → 9 numbers,
`/data/powermanagement` → `{"voltage", "current", "batteryLow", …}`, `/data/odometry` →
`[x, y, rot, vx, vy, omega, seq]` (m, rad, m/s, rad/s; from where the robot was switched
on), `/cam0` → `image/jpeg`, `/data/controllerinfo`, `/data/imageversion`,
`/data/servicestatus/NAME`. `?sid=` is accepted and ignored. As a Robotino 4:
`powermanagement` also says `ext_power` and `num_chargers` (and `batteryType`),
`/data/charger0` … `/data/charger{num_chargers-1}` answer `{"bat1temp", "bat2temp",
"batteryVoltage", "chargerNumber", "chargingCurrent", "state", "state_number", "time",
"version"}` (the fields third-party clients read; the state words are this emulator's),
`POST /data/digitaloutput` `{"num": n, "val": bool}` and `POST /data/digitaloutputarray`
(8 values) switch the outputs, `GET /data/digitaloutputstatus` lists them (8 bools).

After a bump (the bumper closing) the robot ignores motion for `bump_hold_s` (1 s, as
REC's daemon): the motors stop at once and commands go to the robot as zero until then.
With a `speed_setting` the command goes through `controld3`'s shaping first (scaled by
the setting, clamped, ramped at 50 Hz: gridbt/hw/shaping.py), as on the robot.
The robot is `StandaloneRobot` (integrates the commanded velocity) unless a `RestRobot`
is given (the simulator bridge). Faults: `latency_s`, `slow` (per path), `silent`
(requests held unanswered), `fail_next(status)`, `garbage_next()` (malformed JSON, a
truncated frame),
`corrupt_next()` (a frame that does not decode whole), `trickle_s` (a camera that sends
one byte at a time), `drop_next()` (the connection closed without an answer), and
`close()` (the robot gone).
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any, Protocol
from urllib.parse import urlsplit

import cv2
import numpy as np

from gridbt.hw.emulators.httpbase import EmulatorHandler, HttpEmulator
from gridbt.hw.emulators.ioboard import ir_volts
from gridbt.hw.emulators.vapix_server import synthetic_floor
from gridbt.hw.shaping import Controld3Shaper

WATCHDOG_S = 0.2


class RestRobot(Protocol):
    """What the REST emulator needs from the robot behind it (SI units, robot frame)."""

    def command(self, vx: float, vy: float, omega: float) -> None: ...

    def sensors(self) -> Mapping[str, Any]: ...

    def frame(self) -> np.ndarray: ...


class StandaloneRobot:
    """A robot without a world: it moves as commanded; bumper, distances and battery are
    whatever the test sets."""

    def __init__(self, size: tuple[int, int] = (160, 120)) -> None:
        self.bumper = False
        self.distances_m = [0.41] * 9
        self.battery_v = 24.0
        self.size = size
        self._lock = threading.Lock()
        self._cmd = (0.0, 0.0, 0.0)
        self._pose = np.zeros(3)
        self._t = time.monotonic()

    def _advance(self) -> None:
        now = time.monotonic()
        dt, self._t = now - self._t, now
        vx, vy, w = self._cmd
        phi = self._pose[2]
        self._pose += (dt * (vx * math.cos(phi) - vy * math.sin(phi)),
                       dt * (vx * math.sin(phi) + vy * math.cos(phi)), dt * w)

    def command(self, vx: float, vy: float, omega: float) -> None:
        """Set the velocity (m/s, m/s, rad/s)."""
        with self._lock:
            self._advance()
            self._cmd = (vx, vy, omega)

    def sensors(self) -> dict[str, Any]:
        """Bumper, IR voltages, battery, odometry [x, y, rot, vx, vy, omega]."""
        with self._lock:
            self._advance()
            odo = [*map(float, self._pose), *self._cmd]
        return {"bumper": self.bumper, "ir_voltage": [ir_volts(m) for m in self.distances_m],
                "distances_m": list(self.distances_m), "battery_v": self.battery_v,
                "odometry": odo}

    def frame(self) -> np.ndarray:
        """A synthetic floor picture."""
        return synthetic_floor(*self.size)


class RestEmulator(HttpEmulator):
    """The REST server; `url` is what `hardware.base.url` should say."""

    _thread_name = "rest-emulator"

    def __init__(self, robot: RestRobot | None = None, *, ir_units: str = "volts",
                 controller_version: str = "gridbt emulator 1.0",
                 speed_setting: str | None = None) -> None:
        if ir_units not in ("volts", "metres"):
            raise ValueError("ir_units must be volts or metres")
        self.robot: RestRobot = robot or StandaloneRobot()
        #: the robot-side shaping (`controld3`: speed setting, clamp, ramp); None: the
        #: command goes to the robot as it came (a bare test robot)
        self.shaper = Controld3Shaper(speed_setting) if speed_setting is not None else None
        self.ir_units = ir_units
        self.controller_version = controller_version
        self.latency_s: float | Callable[[], float] = 0.0
        #: extra seconds before answering a path ("/data/bumper": 0.35): a slow endpoint
        self.slow: dict[str, float] = {}
        self.silent = False
        #: seconds between the bytes of a /cam0 frame (0: sent at once)
        self.trickle_s = 0.0
        self._last_drive = -1e9
        self._moving = False
        self._seq = 0
        self.drives: list[tuple[float, tuple[float, float, float]]] = []
        self.log: list[tuple[str, str, int]] = []
        self.frames_served = 0
        self.watchdog_stops = 0
        #: on external power (the charging station or a 24 V supply), and how many chargers
        self.ext_power = False
        self.num_chargers = 2
        #: digital outputs 0-7 as switched, and every /data/digitaloutput post (num, val)
        self.outputs = [False] * 8
        self.output_posts: list[tuple[int, bool]] = []
        self._t0 = time.monotonic()
        #: motion ignored this long after the bumper closes (REC's daemon: 1 s)
        self.bump_hold_s = 1.0
        self.bump_holds = 0
        self._bumped = False
        self._hold_until = -1e9
        super().__init__()  # the socket opens last: nothing above may leave it open

    def _workers(self) -> list[tuple[Callable[[], None], str]]:
        """The omnidrive watchdog beside the server, and the shaping at 50 Hz."""
        out = [(self._watchdog, "rest-wd")]
        if self.shaper is not None:
            out.append((self._shape, "rest-shaper"))
        return out

    def _shape(self) -> None:
        """controld3's 50 Hz loop: the shaped velocity goes to the robot every step."""
        assert self.shaper is not None
        while not self._stopping.wait(1.0 / 50.0):
            with self._lock:
                v = self.shaper.advance_to(time.monotonic())
            self.robot.command(*v)

    def _check_bumper(self) -> None:
        """A bump (the bumper closing) stops the motors at once and starts the hold."""
        peek = getattr(self.robot, "peek_bumper", None)   # without counting as a client
        pressed = bool(peek() if peek is not None else self.robot.sensors()["bumper"])
        with self._lock:
            bump = pressed and not self._bumped
            self._bumped = pressed
            if bump:
                self._hold_until = time.monotonic() + self.bump_hold_s
                self.bump_holds += 1
                if self.shaper is not None:   # no ramp: the motors are switched off
                    self.shaper.command(0.0, 0.0, 0.0)
                    self.shaper.velocity = (0.0, 0.0, 0.0)
        if bump:
            self.robot.command(0.0, 0.0, 0.0)

    def holding(self) -> bool:
        """True while motion is ignored after a bump."""
        with self._lock:
            return time.monotonic() < self._hold_until

    def _to_robot(self, vx: float, vy: float, omega: float) -> None:
        if self.holding():
            vx = vy = omega = 0.0
        if self.shaper is None:
            self.robot.command(vx, vy, omega)
        else:
            with self._lock:
                self.shaper.command(vx, vy, omega)

    # -- faults --
    def fail_next(self, status: int = 500, count: int = 1) -> None:
        """Answer the next `count` requests with this HTTP status."""
        self._add_faults("status", status, count)

    def garbage_next(self, count: int = 1) -> None:
        """Answer the next `count` JSON requests with a body that is not JSON."""
        self._add_faults("garbage", 200, count)

    def drop_next(self, count: int = 1) -> None:
        """Close the connection instead of answering the next `count` requests."""
        self._add_faults("drop", 0, count)

    def corrupt_next(self, count: int = 1) -> None:
        """Send the next `count` /cam0 frames with their middle cut out (start and end
        markers intact: a frame that does not decode whole)."""
        self._add_faults("splice", 200, count)

    # -- the robot's side --
    def _watchdog(self) -> None:
        n = 0
        while not self._stopping.wait(0.01):
            n += 1
            if n % 2 == 0:          # the bumper at 50 Hz
                self._check_bumper()
            with self._lock:
                stale = self._moving and time.monotonic() - self._last_drive > WATCHDOG_S
                if stale:
                    self._moving = False
                    self.watchdog_stops += 1
            if stale:
                self._to_robot(0.0, 0.0, 0.0)

    def _drive(self, body: bytes) -> int:
        try:
            v = json.loads(body)
        except ValueError:
            return 400
        if (not isinstance(v, list) or len(v) != 3
                or not all(isinstance(x, int | float) and not isinstance(x, bool)
                           and math.isfinite(x) for x in v)):
            return 400
        cmd = (float(v[0]), float(v[1]), float(v[2]))
        with self._lock:
            self._last_drive = time.monotonic()
            self._moving = any(cmd)
            self.drives.append((self._last_drive, cmd))
        self._to_robot(*cmd)
        return 200

    def _outputs(self, path: str, body: bytes) -> int:
        """POST /data/digitaloutput {"num", "val"} or /data/digitaloutputarray [8 values]."""
        try:
            v = json.loads(body)
        except ValueError:
            return 400
        with self._lock:
            if path == "/data/digitaloutput":
                if (not isinstance(v, dict) or not isinstance(v.get("num"), int)
                        or isinstance(v.get("num"), bool) or not 0 <= v["num"] <= 7
                        or not isinstance(v.get("val"), bool | int)):
                    return 400
                self.outputs[v["num"]] = bool(v["val"])
                self.output_posts.append((v["num"], bool(v["val"])))
                return 200
            if not isinstance(v, list) or len(v) != 8:
                return 400
            self.outputs = [bool(x) for x in v]
            return 200

    def _data(self, path: str) -> Any:
        s = self.robot.sensors()
        if path == "/data/bumper":
            return {"value": bool(s["bumper"])}
        if path == "/data/distancesensorarray":
            key = "ir_voltage" if self.ir_units == "volts" else "distances_m"
            return [round(float(v), 4) for v in s[key]]
        if path == "/data/odometry":
            with self._lock:
                self._seq += 1
                seq = self._seq
            return [round(float(v), 6) for v in s["odometry"][:6]] + [seq]
        if path == "/data/powermanagement":
            volts = float(s["battery_v"])
            return {"voltage": round(volts, 3), "current": 1.2, "batteryLow": volts < 22.5,
                    "batteryLowShutdownCounter": 0, "ext_power": self.ext_power,
                    "num_chargers": self.num_chargers}
        if path.startswith("/data/charger") and path[13:].isdigit() \
                and int(path[13:]) < self.num_chargers:
            charging = self.ext_power
            return {"bat1temp": 24.5, "bat2temp": 25.0,
                    "batteryVoltage": round(float(s["battery_v"]), 3),
                    "chargerNumber": int(path[13:]), "chargingCurrent": 1.5 if charging else 0.0,
                    "state": "charging" if charging else "idle",
                    "state_number": 2 if charging else 0,
                    "time": int(time.monotonic() - self._t0), "version": "emulated 1.0"}
        if path == "/data/digitaloutputstatus":
            with self._lock:
                return list(self.outputs)
        if path == "/data/controllerinfo":
            return {"version": self.controller_version}
        if path == "/data/imageversion":
            return {"version": "4.0.0-emulated"}
        if path.startswith("/data/servicestatus/"):
            return {"name": path.rsplit("/", 1)[-1], "running": True}
        return None

    def _handler_class(self) -> type[EmulatorHandler]:
        emu = self

        class Handler(EmulatorHandler):
            emulator = emu

            def _send(self, status: int, ctype: str, body: bytes, trickle: float = 0.0) -> None:
                self.send_response(status)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                if trickle <= 0:
                    self.wfile.write(body)
                    return
                for i in range(len(body)):  # a trickling camera: one byte at a time
                    if emu._stopping.wait(trickle):
                        return
                    self.wfile.write(body[i:i + 1])
                    self.wfile.flush()

            def _prelude(self) -> tuple[str, str | None]:
                """The path, or a fault that has been served (None: nothing else to do)."""
                path = urlsplit(self.path).path
                if emu.silent:
                    emu._stopping.wait(30.0)
                    self.close_connection = True
                    return path, None
                lat = emu.latency_s() if callable(emu.latency_s) else emu.latency_s
                lat += emu.slow.get(path, 0.0)
                if lat > 0:
                    emu._stopping.wait(lat)
                fault = emu._take_fault()
                if fault and fault[0] == "drop":
                    self.close_connection = True
                    emu.log.append((self.command, path, 0))
                    return path, None
                if fault and fault[0] == "status":
                    emu.log.append((self.command, path, fault[1]))
                    self._send(fault[1], "text/html", f"<html>{fault[1]}</html>".encode())
                    return path, None
                return path, (fault[0] if fault else "")

            def _drive(self) -> None:
                path, fault = self._prelude()
                n = int(self.headers.get("Content-Length") or 0)
                body = self.rfile.read(n) if n else b""
                if fault is None:
                    return
                if path in ("/data/digitaloutput", "/data/digitaloutputarray"):
                    status = emu._outputs(path, body)
                    emu.log.append((self.command, path, status))
                    self._send(status, "application/json", b"{}" if status == 200 else b"")
                    return
                if path != "/data/omnidrive":
                    emu.log.append((self.command, path, 404))
                    self._send(404, "text/plain", b"not found")
                    return
                status = emu._drive(body)
                emu.log.append((self.command, path, status))
                self._send(status, "application/json", b"{}" if status == 200 else b"")

            do_POST = _drive  # noqa: N815
            do_PUT = _drive  # noqa: N815

            def _get(self) -> None:
                path, fault = self._prelude()
                if fault is None:
                    return
                if path == "/cam0":
                    ok, buf = cv2.imencode(".jpg", emu.robot.frame(),
                                           [cv2.IMWRITE_JPEG_QUALITY, 90])
                    body = buf.tobytes()
                    if fault == "garbage":
                        body = body[: len(body) // 2]
                    elif fault == "splice":
                        body = body[: len(body) // 3] + body[2 * len(body) // 3:]
                    emu.frames_served += 1
                    emu.log.append(("GET", path, 200))
                    self._send(200, "image/jpeg", body, trickle=emu.trickle_s)
                    return
                data = emu._data(path)
                if data is None:
                    emu.log.append(("GET", path, 404))
                    self._send(404, "text/plain", b"not found")
                    return
                body = json.dumps(data).encode()
                if fault == "garbage":
                    body = b'{"value": tru' if path == "/data/bumper" else body[:-1] + b",]"
                emu.log.append(("GET", path, 200))
                self._send(200, "application/json", body)

        return Handler
