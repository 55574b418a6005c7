"""A Robotino 4 over its REST API (JSON over HTTP, port 80): `RestBase` and `RestCamera`.

Endpoints (`?sid=NAME` names the client):

- `POST /data/omnidrive` body `[vx, vy, omega]` (m/s, m/s, rad/s, robot frame); it must be
  re-sent at least every 200 ms or the robot stops;
- `GET /data/bumper` → `{"value": bool}`; `/data/distancesensorarray` → 9 numbers (units
  not documented: `ir_units` says which, `hw check` shows them raw);
  `/data/powermanagement` → `{"voltage": V, "current": A, "batteryLow": bool,
  "ext_power": bool, "num_chargers": n, …}`; `/data/charger0` → the first charger's
  `{"state", "state_number", "batteryVoltage", "chargingCurrent", …}` (read with power
  when the robot has chargers; a robot without that endpoint just has no charger shown);
  `/data/odometry` → `[x, y, rot, vx, vy, omega, seq]` (m, m, rad, m/s, m/s, rad/s);
- `POST /data/digitaloutput` body `{"num": n, "val": bool}` (output n, 0-7, as
  third-party clients send it): what `set_output` posts, from a thread of its own;
- `GET /cam0` → one `image/jpeg` frame; `/data/controllerinfo`, `/data/imageversion` for
  versions.

`RestBase` posts the set-point every cycle from its link thread on a kept-alive session of
its own, so the drive never waits behind a sensor; bumper, distances and odometry are
each read by a thread and session of their own (`restpoll.Reader`) every cycle, power
every `power_period_ms`, each request with its own timeout; each cycle makes a frame of
the newest readings. `read()` never blocks. Timeouts, 5xx answers, refused connections
and malformed JSON are retried; when no complete cycle (drive posted, every reading
fresh) came for `silent_ms` the error is latched (named, with the last cause) and raised
by the next `read()`. An answer 4xx (no such endpoint, not allowed) is latched at once:
it will not get better; so is odometry no robot can report (huge, too fast, or a jump
farther than it can drive). The robot's odometry starts wherever the robot was switched
on and wraps its heading at ±π; gridbt unwraps it and takes its changes from the first
reading on, placed at the mission's start pose.
"""

from __future__ import annotations

import json
import math
import time
from typing import Any, NamedTuple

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
from gridbt.hw.drivers.restpoll import Reader, Transient, finite_numbers, request, snippet
from gridbt.hw.drivers.setpoints import checked_rpm, checked_velocity
from gridbt.hw.drivers.vapix import short_reason
from gridbt.hw.interfaces import Clock, Frame, Pose, SensorFrame, Velocity, WallClock

OMNIDRIVE = "/data/omnidrive"
BUMPER = "/data/bumper"
DISTANCES = "/data/distancesensorarray"
POWER = "/data/powermanagement"
ODOMETRY = "/data/odometry"
CHARGER = "/data/charger0"
DIGITAL_OUTPUT = "/data/digitaloutput"
CAMERA = "/cam0"
VERSIONS = ("/data/controllerinfo", "/data/imageversion")


#: what a Robotino's odometry can never report: farther than this from where it was
#: switched on (m), faster than this (m/s, rad/s), or a jump between two readings farther
#: than it can drive (MAX_SPEED_M_S over the time between them, plus JUMP_SLACK_M)
MAX_ODOMETRY_M = 1.0e4
MAX_SPEED_M_S = 3.0
MAX_OMEGA_RAD_S = 12.0
JUMP_SLACK_M = 0.05


class Power(NamedTuple):
    """One /data/powermanagement reading (and /data/charger0's, when there is one)."""

    volts: float
    current: float
    low: bool
    kind: str | None                  # batteryType as the robot names it
    ext_power: bool | None            # on external power (charging station, 24 V supply)
    num_chargers: int | None
    charger: dict[str, Any] | None    # charger 0: state, state_number, battery_v, current_a


def _number(value: Any) -> float | None:
    """A finite JSON number as float, else None."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    return float(value) if ok else None


def wrap_pi(angle: float) -> float:
    """An angle in [-π, π)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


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
        #: the drive's own connection: posts never wait behind a sensor read
        self._session = requests.Session()
        self._session.headers["User-Agent"] = "gridbt-rest"
        self._set: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._set_at = -1e9
        self._odom0: tuple[float, float, float] | None = None
        self._odom_last: tuple[float, float, float] | None = None
        self._odom_seen = 0            # readings of /data/odometry taken in
        self._odom_at = 0.0            # when the last of them came
        self._rot: float | None = None  # the heading unwrapped (the robot wraps it at ±π)
        self._rot_raw = 0.0
        self._wheel_ticks = [0.0, 0.0, 0.0]
        self._battery: Power | None = None
        self.digital_outputs = 0          # what set_output asked for, bit n = output n
        self._outputs_sent = 0
        self._last_problem = "no answer yet"
        self.polls_ok = 0
        self.polls_failed = 0
        #: the last raw body of each endpoint (what `hw check --raw` prints)
        self.raw: dict[str, str] = {}
        self.versions: dict[str, str] = {}
        self._read_versions()
        self._readers = {path: Reader(path, period, fetch, self.clock, self._latch, self.link)
                         for path, period, fetch in (
                             (BUMPER, cycle_s, self._read_bumper),
                             (DISTANCES, cycle_s, self._read_distances),
                             (ODOMETRY, cycle_s, self._read_odometry),
                             (POWER, self.power_period_s, self._read_power))}
        #: digital outputs are posted by a thread of their own (never the drive's)
        self._output_poster = Reader(DIGITAL_OUTPUT, cycle_s, self._post_outputs, self.clock,
                                     self._latch, self.link)
        for reader in (*self._readers.values(), self._output_poster):
            reader.start()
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
        """Requests that failed (timeouts, HTTP errors, malformed JSON): drive posts and
        sensor reads."""
        return self.polls_failed + sum(r.failures for r in getattr(self, "_readers", {}).values())

    # -- HTTP --
    def _request(self, method: str, path: str, body: Any = None,
                 session: requests.Session | None = None) -> requests.Response:
        # never wait past the moment the link counts as silent: the error is due then
        timeout = self.timeout_s
        if self._thread is not None and not self._stopping.is_set():
            timeout = min(timeout, max(0.02, self._last_ok + self.silent_s - self.clock.now()))
        return request(session or self._session, method, self.url, path, self.sid, timeout,
                       body)

    def _get_json(self, path: str, session: requests.Session | None = None) -> Any:
        resp = self._request("GET", path, session=session)
        text = resp.text
        self.raw[path] = text
        try:
            return json.loads(text)
        except ValueError:
            raise Transient(f"GET {path} answered {snippet(text)}, not JSON") from None

    def _read_versions(self) -> None:
        """Controller and image versions, best effort (shown by `hw check`)."""
        for path in VERSIONS:
            try:
                resp = self._request("GET", path)
            except (Transient, BaseError):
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

    def set_output(self, n: int, on: bool) -> None:
        """Switch digital output n (0-7): posted to /data/digitaloutput within a cycle by
        the output thread (a failed post is tried again)."""
        if not 0 <= n <= 7:
            raise ValueError(f"digital output {n} is not 0-7")
        with self._lock:
            if self._error is not None:
                raise self._error
            mask = self.digital_outputs | (1 << n) if on else self.digital_outputs & ~(1 << n)
            self.digital_outputs = mask & 0xFF

    def _post_outputs(self, session: requests.Session) -> int:
        """Post each output whose wanted state differs from the last one posted."""
        with self._lock:
            wanted = self.digital_outputs
        for n in range(8):
            bit = 1 << n
            if (wanted ^ self._outputs_sent) & bit:
                self._request("POST", DIGITAL_OUTPUT, {"num": n, "val": bool(wanted & bit)},
                              session=session)
                self._outputs_sent = (self._outputs_sent & ~bit) | (wanted & bit)
        return self._outputs_sent

    def _zero_setpoint(self) -> None:
        """No velocity, and no watchdog time left."""
        self._set, self._set_at = (0.0, 0.0, 0.0), -1e9

    def _finish(self) -> None:
        """Stop the readers, post a zero set-point (best effort), close the sessions."""
        readers = (*self._readers.values(), self._output_poster)
        for reader in readers:
            reader.stop()
        try:
            self._post_velocity((0.0, 0.0, 0.0))
        except (Transient, BaseError):
            pass
        self._session.close()
        for reader in readers:
            reader.join(self.timeout_s + 1.0)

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
        """One cycle: the drive post (on its own connection), then a frame from the
        readers' newest readings. A cycle is complete when the post went through and every
        reading is fresh (within `silent_s`, power within its period more); a failure is
        counted and kept as the last problem (the silence error names it)."""
        try:
            self._post_velocity(self._command(now))
        except Transient as exc:
            self.polls_failed += 1
            self._last_problem = str(exc)
            return
        readings = {}
        fresh = now   # the link counts as good as its oldest reading (power: a period more)
        for path, reader in self._readers.items():
            got = reader.newest()
            if got is None:
                self._last_problem = f"{reader.problem} (no {path} reading yet)"
                return
            allowed = max(0.0, reader.period_s - self.cycle_s)
            if got[1] + allowed < fresh:
                fresh = got[1] + allowed
                age = (now - got[1]) * 1000
                self._last_problem = f"{reader.problem} (newest {path}: {age:.0f} ms old)"
            readings[path] = got
        odo, _, seen = readings[ODOMETRY]
        if seen != self._odom_seen:
            self._take_odometry(odo, readings[ODOMETRY][1])
            self._odom_seen = seen
        raw = readings[DISTANCES][0]
        distances = tuple(voltage_to_distance(v) if self.ir_units == "volts" else v
                          for v in raw)
        self._battery = readings[POWER][0]
        self._accept(readings[BUMPER][0], raw, distances, odo, min(fresh, now))

    # -- the readers (each on its own thread and session) --
    def _read_bumper(self, session: requests.Session) -> bool:
        bumper = self._get_json(BUMPER, session)
        if not isinstance(bumper, dict) or not isinstance(bumper.get("value"), bool):
            raise Transient(f"GET {BUMPER} answered {snippet(json.dumps(bumper))}, expected "
                            '{"value": true|false}')
        pressed: bool = bumper["value"]
        return pressed

    def _read_distances(self, session: requests.Session) -> list[float]:
        return finite_numbers(self._get_json(DISTANCES, session), 9, DISTANCES)

    def _read_odometry(self, session: requests.Session) -> list[float]:
        return finite_numbers(self._get_json(ODOMETRY, session), 6, ODOMETRY)

    def _read_power(self, session: requests.Session) -> Power:
        p = self._get_json(POWER, session)
        volts = _number(p.get("voltage")) if isinstance(p, dict) else None
        if volts is None:
            raise Transient(f"GET {POWER} answered {snippet(json.dumps(p))}, expected an "
                            "object with a numeric voltage")
        current = _number(p.get("current"))
        kind, ext = p.get("batteryType"), p.get("ext_power")
        chargers = p.get("num_chargers")
        chargers = chargers if isinstance(chargers, int) and not isinstance(chargers, bool) \
            and 0 <= chargers <= 8 else None
        return Power(volts, float("nan") if current is None else current,
                     bool(p.get("batteryLow", False)), kind[:40] if isinstance(kind, str)
                     else None, ext if isinstance(ext, bool) else None, chargers,
                     self._read_charger(session) if chargers else None)

    def _read_charger(self, session: requests.Session) -> dict[str, Any] | None:
        """Charger 0's state as the robot names it, best effort: a robot without the
        endpoint, or an answer not like one, shows no charger (power is read all the same)."""
        try:
            c = self._get_json(CHARGER, session)
        except (Transient, BaseError):
            return None
        if not isinstance(c, dict):
            return None
        state = c.get("state")
        return {"state": state[:40] if isinstance(state, str) else None,
                "state_number": c.get("state_number") if isinstance(c.get("state_number"), int)
                else None,
                "battery_v": _number(c.get("batteryVoltage")),
                "current_a": _number(c.get("chargingCurrent"))}

    def _take_odometry(self, odo: list[float], at: float) -> None:
        """A new odometry reading: refuse what no robot reports (an error naming the
        link), unwrap its heading, count the wheel travel it means."""
        x, y, rot, vx, vy, w = odo[:6]
        if (max(abs(x), abs(y)) > MAX_ODOMETRY_M or abs(rot) > 4 * math.pi
                or math.hypot(vx, vy) > MAX_SPEED_M_S or abs(w) > MAX_OMEGA_RAD_S):
            raise BaseError(f"{self.link}: impossible odometry {[x, y, rot, vx, vy, w]} from "
                            f"{ODOMETRY} (no Robotino is there or moves that fast)")
        if self._odom_last is not None:
            x1, y1, _ = self._odom_last
            jump = math.hypot(x - x1, y - y1)
            reach = MAX_SPEED_M_S * max(at - self._odom_at, self.cycle_s) + JUMP_SLACK_M
            if jump > reach:
                raise BaseError(f"{self.link}: odometry jumped {jump:.3f} m in "
                                f"{(at - self._odom_at) * 1000:.0f} ms (farther than the "
                                f"robot can drive: at most {reach:.3f} m)")
        if self._rot is None:
            self._rot = rot
        else:   # the robot wraps its heading to [-π, π): take the shortest change
            self._rot += wrap_pi(rot - self._rot_raw)
        self._rot_raw = rot
        self._odom_at = at
        self._wheels_from(x, y, self._rot)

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
                odo: list[float], fresh: float) -> None:
        assert self._battery is not None and self._rot is not None
        now = self.clock.now()
        power = self._battery
        volts, current, low, kind = power.volts, power.current, power.low, power.kind
        pose = self._pose(odo[0], odo[1], self._rot)
        vel = Velocity(odo[3] * 1000.0, odo[4] * 1000.0, math.degrees(odo[5]))
        # the REST API reports no wheels: the motor speeds the measured velocity means
        rpm = wheel_rpm(vel.vx, vel.vy, vel.omega, self.geometry)
        with self._lock:
            self.polls_ok += 1
            self._last_ok = max(self._last_ok, fresh)
            self._frame = SensorFrame(
                stamp=now, odometry=pose, velocity=vel, bumper=bumper,
                distances_m=distances, battery_v=volts,
                extra={"current_a": current, "battery_low": low, "battery_type": kind,
                       "ext_power": power.ext_power, "num_chargers": power.num_chargers,
                       "charger0": power.charger, "digital_outputs": self._outputs_sent,
                       "distances_raw": tuple(raw),
                       "ir_units": self.ir_units, "motor_rpm": rpm,
                       "motor_ticks": tuple(self._wheel_ticks),
                       "frames_ok": self.polls_ok, "frames_bad": self.bad_frames,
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
