"""A Robotino 4 over its REST API (JSON over HTTP, port 80): `RestBase` and `RestCamera`.

Endpoints (`?sid=NAME` names the client):

- `POST /data/omnidrive` body `[vx, vy, omega]` (m/s, m/s, rad/s, robot frame); it must be
  re-sent at least every 200 ms or the robot stops;
- `GET /data/bumper` → `{"value": bool}`; `/data/distancesensorarray` → 9 numbers (units
  not documented: `ir_units` says which, `hw check` shows them raw);
  `/data/powermanagement` → `{"voltage": V, "current": A, "batteryLow": bool, …}`;
  `/data/odometry` → `[x, y, rot, vx, vy, omega, seq]` (m, m, rad, m/s, m/s, rad/s);
- `GET /cam0` → one `image/jpeg` frame; `/data/controllerinfo`, `/data/imageversion` for
  versions.

`RestBase` runs one background thread with one kept-alive `requests.Session`: every cycle
it posts the set-point, then polls bumper, distances and odometry; power every
`power_period_ms`. `read()` never blocks. Timeouts, 5xx answers, refused connections and
malformed JSON are retried every cycle; when no complete poll succeeded for `silent_ms`
the error is latched (named, with the last cause) and raised by the next `read()`.
An answer 4xx (no such endpoint, not allowed) is latched at once: it will not get better.
The robot's odometry starts wherever the robot was switched on; gridbt takes its changes
from the first reading on, placed at the mission's start pose.
"""

from __future__ import annotations

import json
import math
import time
from typing import Any

import numpy as np
import requests
import urllib3

from gridbt.control.kinematics import (
    DEFAULT_GEOMETRY,
    OmniGeometry,
    integrate_pose,
    robot_velocity,
    wheel_rpm,
)
from gridbt.errors import BaseError, CameraError
from gridbt.hw.drivers.ea09 import voltage_to_distance
from gridbt.hw.drivers.images import (
    CorruptFrame,
    FrameMissed,
    decode_image,
    image_size,
    read_whole,
)
from gridbt.hw.drivers.liveness import BackgroundLink
from gridbt.hw.drivers.setpoints import checked_rpm, checked_velocity
from gridbt.hw.drivers.vapix import short_reason
from gridbt.hw.interfaces import Clock, Frame, Pose, SensorFrame, Velocity, WallClock

OMNIDRIVE = "/data/omnidrive"
BUMPER = "/data/bumper"
DISTANCES = "/data/distancesensorarray"
POWER = "/data/powermanagement"
ODOMETRY = "/data/odometry"
CAMERA = "/cam0"
VERSIONS = ("/data/controllerinfo", "/data/imageversion")


class _Transient(Exception):
    """A failed poll worth trying again next cycle (timeout, 5xx, refused, bad JSON)."""


def _snippet(body: bytes | str, n: int = 60) -> str:
    text = body.decode("latin-1") if isinstance(body, bytes) else body
    text = text.strip().replace("\n", " ")
    return repr(text[:n] + ("…" if len(text) > n else ""))


def _finite_numbers(value: Any, n: int, path: str) -> list[float]:
    if (not isinstance(value, list) or len(value) < n
            or not all(isinstance(v, int | float) and not isinstance(v, bool)
                       and math.isfinite(v) for v in value[:n])):
        raise _Transient(f"GET {path} answered {_snippet(json.dumps(value))}, expected "
                         f"{n} numbers")
    return [float(v) for v in value[:n]]


class RestBase(BackgroundLink):
    """A `Base` on a Robotino 4: set-points posted and sensors polled off the tick thread.

    The thread, `read()`, `stop()` and `close()` are BackgroundLink's; this class is the
    poll and the REST endpoints.
    """

    _activity = "poll"
    # latched silence ends the poll thread (the robot stops by itself without posts)
    _stop_when_silent = True

    def __init__(
        self,
        url: str,
        *,
        cycle_ms: float = 50.0,
        power_period_ms: float = 700.0,
        timeout_ms: float = 200.0,
        watchdog_ms: float = 250.0,
        silent_ms: float = 500.0,
        ir_units: str = "volts",
        sid: str = "gridbt",
        clock: Clock | None = None,
        start_pose: Pose | None = None,
        geometry: OmniGeometry = DEFAULT_GEOMETRY,
    ) -> None:
        if ir_units not in ("volts", "metres"):
            raise BaseError(f"ir_units must be volts or metres, got {ir_units!r}")
        self.url = url.rstrip("/")
        cycle_s, silent_s = cycle_ms / 1000.0, silent_ms / 1000.0
        self.timeout_s = timeout_ms / 1000.0
        # max_age_s: silence plus two cycles plus one request timeout (a poll can be that late)
        super().__init__(cycle_s=cycle_s, silent_s=silent_s,
                         max_age_s=silent_s + 2 * cycle_s + self.timeout_s,
                         first_wait_s=silent_s + 4 * self.timeout_s + 0.5,
                         join_timeout_s=2.0 + 6 * self.timeout_s, clock=clock)
        self.power_period_s = power_period_ms / 1000.0
        self.watchdog_s = watchdog_ms / 1000.0
        self.ir_units = ir_units
        self.sid = sid
        self.geometry = geometry
        self._start_pose = start_pose or Pose()
        self._session = requests.Session()
        self._session.headers["User-Agent"] = "gridbt-rest"
        self._set: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._set_at = -1e9
        self._odom0: tuple[float, float, float] | None = None
        self._odom_last: tuple[float, float, float] | None = None
        self._wheel_ticks = [0.0, 0.0, 0.0]
        self._battery: tuple[float, float, bool] | None = None
        self._power_at = -1e9
        self._last_problem = "no answer yet"
        self.polls_ok = 0
        self.polls_failed = 0
        #: the last raw body of each endpoint (what `hw check --raw` prints)
        self.raw: dict[str, str] = {}
        self.versions: dict[str, str] = {}
        self._read_versions()
        self._start(f"rest {self.url}")

    @property
    def link(self) -> str:
        """'robot at URL'."""
        return f"robot at {self.url}"

    @property
    def frames_ok(self) -> int:
        """Complete polls (set-point posted, sensors read)."""
        return self.polls_ok

    @property
    def bad_frames(self) -> int:
        """Polls that failed (timeouts, HTTP errors, malformed JSON)."""
        return self.polls_failed

    # -- HTTP --
    def _request(self, method: str, path: str, body: Any = None) -> requests.Response:
        # never wait past the moment the link counts as silent: the error is due then
        timeout = self.timeout_s
        if self._thread is not None and not self._stopping.is_set():
            timeout = min(timeout, max(0.02, self._last_ok + self.silent_s - self.clock.now()))
        try:
            resp = self._session.request(method, f"{self.url}{path}", params={"sid": self.sid},
                                         json=body, timeout=timeout)
        except requests.Timeout:
            raise _Transient(f"{method} {path}: no answer within "
                             f"{timeout * 1000:.0f} ms") from None
        except requests.RequestException as exc:
            raise _Transient(f"{method} {path}: {short_reason(exc)}") from None
        if resp.status_code >= 500:
            raise _Transient(f"{method} {path} answered HTTP {resp.status_code}")
        if resp.status_code >= 300:
            raise BaseError(f"robot at {self.url}: {method} {path} answered HTTP "
                            f"{resp.status_code} (is this a Robotino 4 with the REST API?)")
        return resp

    def _get_json(self, path: str) -> Any:
        resp = self._request("GET", path)
        text = resp.text
        self.raw[path] = text
        try:
            return json.loads(text)
        except ValueError:
            raise _Transient(f"GET {path} answered {_snippet(text)}, not JSON") from None

    def _read_versions(self) -> None:
        """Controller and image versions, best effort (shown by `hw check`)."""
        for path in VERSIONS:
            try:
                resp = self._request("GET", path)
            except (_Transient, BaseError):
                continue
            self.versions[path.rsplit("/", 1)[-1]] = resp.text.strip()[:200]

    # -- Base protocol --
    def set_velocity(self, vx: float, vy: float, omega: float) -> None:
        """Command a robot velocity (mm/s, deg/s); must be refreshed within the watchdog.
        A non-finite or out-of-range value raises BaseError and changes nothing."""
        values = checked_velocity(self.link, vx, vy, omega)
        with self._lock:
            if self._error is not None:
                raise self._error
            self._set = values
            self._set_at = self.clock.now()

    def set_motor_rpm(self, rpm0: float, rpm1: float, rpm2: float) -> None:
        """The robot velocity that turns the motors at these speeds (`hw check --wheels`)."""
        rpm = checked_rpm(self.link, rpm0, rpm1, rpm2)
        self.set_velocity(*robot_velocity(*rpm, geom=self.geometry))

    def _zero_setpoint(self) -> None:
        """No velocity, and no watchdog time left."""
        self._set, self._set_at = (0.0, 0.0, 0.0), -1e9

    def _finish(self) -> None:
        """Post a zero set-point (best effort), then close the session."""
        try:
            self._post_velocity((0.0, 0.0, 0.0))
        except (_Transient, BaseError):
            pass
        self._session.close()

    # -- the poll thread --
    def _silent_message(self) -> str:
        return (f"robot at {self.url} not answering: no complete poll for "
                f"{self.silent_s * 1000:.0f} ms (last: {self._last_problem})")

    def _command(self, now: float) -> tuple[float, float, float]:
        with self._lock:
            if self._error is not None or now - self._set_at > self.watchdog_s:
                return (0.0, 0.0, 0.0)
            return self._set

    def _post_velocity(self, cmd: tuple[float, float, float]) -> None:
        vx, vy, w = cmd
        self._request("POST", OMNIDRIVE, [vx / 1000.0, vy / 1000.0, math.radians(w)])

    def _cycle(self, now: float) -> None:
        """One poll; a transient failure is counted and kept as the last problem (the
        silence error names it), and the next cycle tries again."""
        try:
            self._poll(now)
        except _Transient as exc:
            self.polls_failed += 1
            self._last_problem = str(exc)

    def _poll(self, now: float) -> None:
        self._post_velocity(self._command(now))
        bumper = self._get_json(BUMPER)
        if not isinstance(bumper, dict) or not isinstance(bumper.get("value"), bool):
            raise _Transient(f"GET {BUMPER} answered {_snippet(json.dumps(bumper))}, expected "
                             '{"value": true|false}')
        raw = _finite_numbers(self._get_json(DISTANCES), 9, DISTANCES)
        odo = _finite_numbers(self._get_json(ODOMETRY), 6, ODOMETRY)
        if self._battery is None or now - self._power_at >= self.power_period_s:
            self._battery = self._power()
            self._power_at = now
        distances = tuple(voltage_to_distance(v) if self.ir_units == "volts" else v
                          for v in raw)
        self._accept(bumper["value"], raw, distances, odo)

    def _power(self) -> tuple[float, float, bool]:
        p = self._get_json(POWER)
        volts = p.get("voltage") if isinstance(p, dict) else None
        if not isinstance(volts, int | float) or isinstance(volts, bool) \
                or not math.isfinite(volts):
            raise _Transient(f"GET {POWER} answered {_snippet(json.dumps(p))}, expected an "
                             "object with a numeric voltage")
        current = p.get("current")
        current = float(current) if isinstance(current, int | float) \
            and not isinstance(current, bool) and math.isfinite(current) else float("nan")
        return float(volts), current, bool(p.get("batteryLow", False))

    def _pose(self, x: float, y: float, rot: float) -> Pose:
        """The robot's odometry (m, rad) since the first reading, placed at the start pose."""
        if self._odom0 is None:
            self._odom0 = (x, y, rot)
        x0, y0, r0 = self._odom0
        c, s = math.cos(-r0), math.sin(-r0)
        dx, dy = (x - x0) * 1000.0, (y - y0) * 1000.0
        fwd, left = c * dx - s * dy, s * dx + c * dy  # in the robot frame at the first reading
        p = integrate_pose(self._start_pose, fwd, left, 0.0)
        return Pose(p.x, p.y, self._start_pose.phi_deg + math.degrees(rot - r0))

    def _wheels_from(self, x: float, y: float, rot: float) -> None:
        """Wheel travel (encoder ticks) that the odometry's change since the last poll means;
        the REST API reports no wheels, `hw check --wheels` compares these."""
        if self._odom_last is not None:
            x1, y1, r1 = self._odom_last
            c, s = math.cos(-r1), math.sin(-r1)
            dx, dy = (x - x1) * 1000.0, (y - y1) * 1000.0
            revs = np.array(wheel_rpm(c * dx - s * dy, s * dx + c * dy,
                                      math.degrees(rot - r1), self.geometry)) / 60.0
            for i in range(3):
                self._wheel_ticks[i] += float(revs[i] * self.geometry.ticks_per_rev)
        self._odom_last = (x, y, rot)

    def _accept(self, bumper: bool, raw: list[float], distances: tuple[float, ...],
                odo: list[float]) -> None:
        assert self._battery is not None
        now = self.clock.now()
        volts, current, low = self._battery
        pose = self._pose(odo[0], odo[1], odo[2])
        self._wheels_from(odo[0], odo[1], odo[2])
        vel = Velocity(odo[3] * 1000.0, odo[4] * 1000.0, math.degrees(odo[5]))
        # the REST API reports no wheels: the motor speeds the measured velocity means
        rpm = wheel_rpm(vel.vx, vel.vy, vel.omega, self.geometry)
        with self._lock:
            self.polls_ok += 1
            self._last_ok = now
            self._frame = SensorFrame(
                stamp=now, odometry=pose, velocity=vel, bumper=bumper,
                distances_m=distances, battery_v=volts,
                extra={"current_a": current, "battery_low": low, "distances_raw": tuple(raw),
                       "ir_units": self.ir_units, "motor_rpm": rpm,
                       "motor_ticks": tuple(self._wheel_ticks),
                       "frames_ok": self.polls_ok, "frames_bad": self.polls_failed,
                       **({"versions": dict(self.versions)} if self.versions else {})},
            )
        self._first.set()


class RestCamera:
    """A `Camera` on a Robotino 4's `/cam0`: one JPEG per request, stamped with the request
    time, refused unless it is the calibrated resolution (checked on open). Each frame has
    a total deadline (`timeout_s`, retries included), checked between received chunks."""

    def __init__(self, url: str, *, size: tuple[int, int], timeout_s: float = 2.0,
                 retries: int = 2, backoff_s: float = 0.1, sid: str = "gridbt",
                 clock: Clock | None = None, calibration_name: str = "the calibration") -> None:
        self.url = url.rstrip("/")
        self.size = size
        self.timeout_s = timeout_s
        self.retries = retries
        self.backoff_s = backoff_s
        self.sid = sid
        self.clock: Clock = clock or WallClock()
        self.calibration_name = calibration_name
        self.last_latency_s: float | None = None
        self.auth_scheme = "none"
        self.reported_size: tuple[int, int] | None = None
        self.corrupt_frames = 0
        self._session = requests.Session()
        self._session.headers["User-Agent"] = "gridbt-rest"
        self._seq = 0
        self._closed = False
        try:
            self.grab()
        except BaseException:
            self.close()
            raise

    def grab(self) -> Frame:
        """One frame by the deadline; FrameMissed when it could not be had, CameraError at
        once for a wrong size, a 4xx or a wrong content type."""
        if self._closed:
            raise CameraError(f"camera at {self.url} is closed")
        deadline = time.monotonic() + self.timeout_s
        attempts = 0
        while True:
            stamp, t0 = self.clock.now(), time.monotonic()
            try:
                img = self._fetch(deadline)
            except FrameMissed as exc:
                self.corrupt_frames += isinstance(exc, CorruptFrame)
                attempts += 1
                pause = self.backoff_s * (2 ** (attempts - 1))
                if attempts > self.retries or time.monotonic() + pause >= deadline:
                    raise type(exc)(f"camera at {self.url}: {CAMERA} failed after {attempts} "
                                    f"attempt{'s' if attempts > 1 else ''}: {exc}") from None
                time.sleep(pause)
                continue
            self.last_latency_s = time.monotonic() - t0
            self._seq += 1
            return Frame(image=img, stamp=stamp, seq=self._seq)

    def _fetch(self, deadline: float) -> np.ndarray:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise FrameMissed(f"no frame within {self.timeout_s:g} s")
        try:
            resp = self._session.get(f"{self.url}{CAMERA}", params={"sid": self.sid},
                                     timeout=remaining, stream=True)
        except requests.Timeout:
            raise FrameMissed(f"no answer within {remaining:.2g} s") from None
        except requests.RequestException as exc:
            raise FrameMissed(short_reason(exc)) from None
        try:
            if resp.status_code >= 500:
                raise FrameMissed(f"HTTP {resp.status_code}")
            if resp.status_code != 200:
                raise CameraError(f"camera at {self.url} answered {CAMERA} with HTTP "
                                  f"{resp.status_code} (expected 200)")
            ctype = resp.headers.get("Content-Type", "").split(";")[0].strip().lower()
            if ctype not in ("image/jpeg", "image/jpg"):
                raise CameraError(f"camera at {self.url} sent {ctype[:40] or 'no content type'}"
                                  f" for {CAMERA}, expected image/jpeg")
        except BaseException:
            resp.close()
            raise
        try:
            body = read_whole(resp, deadline, f"JPEG from {CAMERA}")
        except (requests.RequestException, urllib3.exceptions.HTTPError, OSError) as exc:
            raise FrameMissed(f"reading {CAMERA}: {short_reason(exc)}") from None
        w, h = image_size(body.rstrip(b"\r\n"), "jpeg")
        self.reported_size = (w, h)
        if (w, h) != tuple(self.size):
            raise CameraError(f"camera at {self.url} sends {w}x{h} frames but "
                              f"{self.calibration_name} is for {self.size[0]}x{self.size[1]}; "
                              f"calibrate at {w}x{h}")
        return decode_image(body, "jpeg", self.size)

    def close(self) -> None:
        """Close the session (idempotent)."""
        self._closed = True
        self._session.close()

    def __enter__(self) -> RestCamera:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
