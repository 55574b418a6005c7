"""Mission section `hardware:`: which robot base and which camera, and how to reach them.

`hardware.base.driver` picks the robot link: `ea09` (the I/O board on a serial port),
`api1` (OpenRobotinoAPI 1 over TCP, the old Robotino from a laptop) or `rest` (a
Robotino 4's REST API). `hardware.camera.driver` picks `vapix` (an AXIS camera) or `rest`
(the Robotino 4's own camera, at the base's URL unless it names its own).

No address or port has a default: gridbt only contacts what the mission (or the command
line) names. The example missions carry the placeholders ROBOT and CAMERA, refused by
`check_placeholders` until they are replaced. The camera password never appears here:
`password_env` names the environment variable that holds it, and a URL may not carry
credentials either.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal
from urllib.parse import urlsplit

from gridbt.config.schema import doc, secret_message
from gridbt.errors import ConfigError
from gridbt.hw.interfaces import MotionLimits
from gridbt.hw.shaping import ROBOTINO4_LIMITS

_RESOLUTION = re.compile(r"^\s*(\d+)\s*x\s*(\d+)\s*$")
_ENV_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_ENV_EXPECTED = ("the name of an environment variable (letters, digits and _, such as "
                 "GRIDBT_CAMERA_PASSWORD) that holds the password, not the password")

#: Stand-ins for an address in the example missions; gridbt refuses them until replaced.
PLACEHOLDERS = ("ROBOT", "CAMERA")


def parse_resolution(text: str, key: str = "resolution") -> tuple[int, int]:
    """'160x120' → (160, 120); ConfigError naming `key` otherwise."""
    m = _RESOLUTION.match(text)
    if not m or int(m.group(1)) <= 0 or int(m.group(2)) <= 0:
        raise ConfigError(key, f"{text!r} is not a resolution like 160x120")
    return int(m.group(1)), int(m.group(2))


def check_http_url(url: str, key: str = "url") -> None:
    """An http(s) URL with a host and without credentials, or ConfigError naming `key`."""
    try:
        parts = urlsplit(url)
        hostname = parts.hostname
        has_userinfo = "@" in parts.netloc
        parts.port  # noqa: B018 - a malformed port raises ValueError here
    except ValueError:
        raise ConfigError(key, "is not an http:// URL with a host") from None
    if has_userinfo:
        raise ConfigError(key, "no credentials in the URL: set `user` and put the password in "
                          "the environment variable named by password_env")
    if parts.scheme not in ("http", "https") or not hostname:
        raise ConfigError(key, "is not an http:// URL with a host")


def url_host(url: str) -> str:
    """The host part of a URL as written (case kept), without port or credentials."""
    netloc = urlsplit(url).netloc.rsplit("@", 1)[-1]
    if netloc.startswith("["):
        return netloc[1:netloc.find("]")] if "]" in netloc else netloc
    return netloc.split(":", 1)[0]


def _nonempty(value: str, key: str, what: str) -> None:
    if not value.strip():
        raise ConfigError(key, f"empty {what}")


# ----- drive geometry --------------------------------------------------------------------
#: REC's drive layouts: (wheel radius mm, centre to wheel mm, gear); controld2.conf
#: (Robotino 1/2) and controld3.conf (Robotino 3, and 4 with the same base)
GEOMETRIES: dict[str, tuple[float, float, float]] = {
    "robotino2": (40.0, 132.0, 16.0),
    "robotino3": (60.0, 175.0, 32.0),
}


@dataclass(frozen=True, kw_only=True)
class GeometryConfig:
    """`hardware.base.geometry` as numbers, for a base that is neither REC layout."""

    wheel_radius_mm: float = doc("wheel radius, mm", gt=0, le=500)
    centre_to_wheel_mm: float = doc("robot centre to wheel centre, mm (older Robotino 1 "
                                    "firmware: 125)", gt=0, le=2000)
    gear: float = doc("motor revolutions per wheel revolution", gt=0, le=1000)


Geometry = Literal["robotino2", "robotino3"] | GeometryConfig
_GEOMETRY_DOC = ("the drive layout the wheel kinematics use: robotino2 (wheel radius 40 mm, "
                 "centre to wheel 132 mm, gear 16), robotino3 (60 / 175 / 32, also the "
                 "Robotino 4) or {wheel_radius_mm, centre_to_wheel_mm, gear}")


def geometry_numbers(geometry: Geometry) -> tuple[float, float, float]:
    """(wheel radius mm, centre to wheel mm, gear) of a geometry choice."""
    if isinstance(geometry, GeometryConfig):
        return geometry.wheel_radius_mm, geometry.centre_to_wheel_mm, geometry.gear
    return GEOMETRIES[geometry]


def describe_geometry(geometry: Geometry) -> str:
    """'robotino2 (wheel radius 40 mm, centre to wheel 132 mm, gear 16)'."""
    name = "custom" if isinstance(geometry, GeometryConfig) else geometry
    r, rb, gear = geometry_numbers(geometry)
    return f"{name} (wheel radius {r:g} mm, centre to wheel {rb:g} mm, gear {gear:g})"


# ----- bases -----------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class Ea09Config:
    """`hardware.base` with `driver: ea09`: the I/O board on a serial port (a PC wired to it)."""

    driver: Literal["ea09"] = doc("the robot link: ea09, api1 or rest")
    port: str = doc("serial port of the I/O board, e.g. /dev/ttyUSB0 (no default)")
    cycle_ms: float = doc("exchange period, ms", 20.0, gt=0, le=100)
    baudrate: int = doc("serial speed (the board speaks 115200 8N1)", 115200, gt=0)
    watchdog_ms: float = doc("zero the motors when set_velocity is older than this, ms",
                             250.0, gt=0, le=2000)
    silent_ms: float = doc("fail when no valid reply came for this long, ms", 500.0, gt=0,
                           le=10000)
    hold_ms: float = doc("the link keeper sends zero and lets go of the port when no fresh "
                         "set-point came for this long, or gridbt is gone (the board has no "
                         "stop of its own; REC's daemon: 500), ms", 500.0, gt=0, le=2000)
    geometry: Geometry = doc(_GEOMETRY_DOC, "robotino2")
    digital_outputs: int = doc("digital outputs 0-7 as a bit mask", 0, ge=0, le=255)

    def __post_init__(self) -> None:
        _nonempty(self.port, "port", "serial port name")
        if self.hold_ms < 2 * self.cycle_ms:
            raise ConfigError("hold_ms",
                              f"must be at least two cycles ({2 * self.cycle_ms:g} ms)")
        if self.silent_ms < 2 * self.cycle_ms:
            raise ConfigError("silent_ms",
                              f"must be at least two cycles ({2 * self.cycle_ms:g} ms)")

    @property
    def link(self) -> str:
        """Where the board is, for messages."""
        return self.port


@dataclass(frozen=True, kw_only=True)
class Api1Config:
    """`hardware.base` with `driver: api1`: the old Robotino over OpenRobotinoAPI 1 (TCP)."""

    driver: Literal["api1"] = doc("the robot link: ea09, api1 or rest")
    host: str = doc("the robot's address (no default)")
    port: int = doc("the robot's API1 TCP port (the robot listens on 80)", ge=1, le=65535)
    cycle_ms: float = doc("IOControl period, ms (the reference client sends every 30 ms)",
                          30.0, gt=0, le=100)
    watchdog_ms: float = doc("zero the motors when set_velocity is older than this, ms",
                             250.0, gt=0, le=2000)
    silent_ms: float = doc("fail when no IOStatus came for this long, ms", 500.0, gt=0,
                           le=10000)
    connect_timeout_ms: float = doc("TCP connect and first-answer timeout, ms", 2000.0, gt=0,
                                    le=60000)
    geometry: Geometry = doc(_GEOMETRY_DOC, "robotino2")
    digital_outputs: int = doc("digital outputs 0-7 as a bit mask", 0, ge=0, le=255)

    def __post_init__(self) -> None:
        _nonempty(self.host, "host", "host name")
        if self.silent_ms < 2 * self.cycle_ms:
            raise ConfigError("silent_ms",
                              f"must be at least two cycles ({2 * self.cycle_ms:g} ms)")

    @property
    def link(self) -> str:
        """Where the robot is, for messages."""
        return f"{self.host}:{self.port}"


@dataclass(frozen=True, kw_only=True)
class RestConfig:
    """`hardware.base` with `driver: rest`: a Robotino 4 over its REST API (JSON over HTTP)."""

    driver: Literal["rest"] = doc("the robot link: ea09, api1 or rest")
    url: str = doc("the robot's base URL, http://ADDRESS (no default)")
    cycle_ms: float = doc("omnidrive and sensor poll period, ms (the robot stops after 200 ms "
                          "without omnidrive)", 50.0, gt=0, le=100)
    power_period_ms: float = doc("power-management poll period, ms (1-2 Hz)", 700.0, ge=500,
                                 le=1000)
    timeout_ms: float = doc("timeout of one HTTP request, ms", 200.0, gt=0, le=5000)
    watchdog_ms: float = doc("zero the motors when set_velocity is older than this, ms",
                             250.0, gt=0, le=2000)
    silent_ms: float = doc("fail when no complete poll succeeded for this long, ms", 500.0,
                           gt=0, le=10000)
    ir_units: Literal["volts", "metres"] = doc(
        "what /data/distancesensorarray returns (not documented: `hw check` shows the raw "
        "numbers); volts go through the IR sensor curve", "volts")
    sid: str = doc("client name sent as ?sid=", "gridbt")
    geometry: Geometry = doc(_GEOMETRY_DOC, "robotino3")
    shaping: Literal["robotino4", "none"] = doc(
        "what the robot's daemon does to a command: robotino4 (controld3's defaults: ramp "
        "0.4 m/s² and 180 deg/s², clamp 0.8 m/s and 180 deg/s; gridbt's motion stays "
        "within them) or none", "robotino4")

    def __post_init__(self) -> None:
        check_http_url(self.url, "url")
        if self.silent_ms < 2 * self.cycle_ms:
            raise ConfigError("silent_ms",
                              f"must be at least two cycles ({2 * self.cycle_ms:g} ms)")
        if not re.fullmatch(r"[A-Za-z0-9_.-]+", self.sid):
            raise ConfigError("sid", f"{self.sid!r} is not a plain client name")

    @property
    def link(self) -> str:
        """Where the robot is, for messages."""
        return self.url.rstrip("/")

    @property
    def limits(self) -> MotionLimits | None:
        """The robot's own ramp and clamp, which gridbt's motion must stay within."""
        return ROBOTINO4_LIMITS if self.shaping == "robotino4" else None


BaseConfig = Ea09Config | Api1Config | RestConfig


# ----- cameras ---------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class VapixConfig:
    """`hardware.camera` with `driver: vapix`: an AXIS camera over VAPIX HTTP."""

    driver: Literal["vapix"] = doc("the camera: vapix or rest")
    url: str = doc("camera base URL, http://ADDRESS (no default, no credentials)")
    user: str | None = doc("user name for Basic/Digest auth (null: no credentials)", "root",
                           secret="a user name (text) or null")
    password_env: str = doc("environment variable holding the camera password",
                            "GRIDBT_CAMERA_PASSWORD", secret=_ENV_EXPECTED)
    resolution: str = doc("image size asked for; must match the calibration", "160x120")
    mode: Literal["mjpeg", "jpeg", "bmp"] = doc(
        "mjpeg: the mjpg/video.cgi stream at the calibrated resolution and the control rate "
        "(Axis advises snapshots only below 1 frame/s); jpeg or bmp: one snapshot per frame "
        "(bitmaps depend on the camera model)", "mjpeg")
    compression: int | None = doc("JPEG/MJPEG compression 0-100 (camera default if unset)",
                                  None, ge=0, le=100)
    fps: int | None = doc("MJPEG frame rate asked for (fps, or req_fps on a VAPIX 2 camera; "
                          "default: the control rate, executive.tick_hz, at most 30)", None,
                          gt=0, le=30)
    connect_timeout_s: float = doc("TCP connect timeout, s", 2.0, gt=0, le=60)
    read_timeout_s: float = doc("timeout of one socket read, s", 2.0, gt=0, le=60)
    frame_timeout_s: float = doc("total deadline of one frame, retries included; the mission "
                                 "stops when no good frame came for this long, s", 2.0, gt=0,
                                 le=60)
    retries: int = doc("extra attempts after a timeout, 5xx or corrupt image (within the "
                       "frame's deadline)", 2, ge=0, le=10)
    backoff_s: float = doc("wait before the first retry, doubled each time, s", 0.1, ge=0, le=10)
    first_frame_timeout_s: float = doc("how long the background grabber waits for frame one, s",
                                       5.0, gt=0, le=60)
    allow_basic: bool = doc("accept Basic auth over plain http, which sends the password "
                            "readable (Digest is always preferred)", False)

    def __post_init__(self) -> None:
        parse_resolution(self.resolution)
        check_http_url(self.url, "url")
        if not _ENV_NAME.match(self.password_env):  # the password itself, typed here?
            raise ConfigError("password_env", secret_message(_ENV_EXPECTED, self.password_env))

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the configured resolution."""
        return parse_resolution(self.resolution)


@dataclass(frozen=True, kw_only=True)
class RestCameraConfig:
    """`hardware.camera` with `driver: rest`: a Robotino 4's camera (`/cam0` JPEG frames)."""

    driver: Literal["rest"] = doc("the camera: vapix or rest")
    url: str | None = doc("the robot's base URL (default: hardware.base.url)", None)
    timeout_s: float = doc("total deadline of one frame, retries included; the mission stops "
                           "when no good frame came for this long, s", 2.0, gt=0, le=60)
    retries: int = doc("extra attempts after a timeout, 5xx or corrupt image", 2, ge=0, le=10)
    backoff_s: float = doc("wait before the first retry, doubled each time, s", 0.1, ge=0, le=10)
    first_frame_timeout_s: float = doc("how long the background grabber waits for frame one, s",
                                       5.0, gt=0, le=60)

    def __post_init__(self) -> None:
        if self.url is not None:
            check_http_url(self.url, "url")


CameraConfig = VapixConfig | RestCameraConfig


@dataclass(frozen=True)
class HardwareConfig:
    """Mission section `hardware:` (used when `robot: robotino`): a base and a camera."""

    base: BaseConfig | None = doc("the robot link (driver: ea09, api1 or rest)", None)
    camera: CameraConfig | None = doc("the camera (driver: vapix or rest)", None)


# ----- checks before anything is opened ------------------------------------------------
def require(cfg: HardwareConfig) -> tuple[BaseConfig, CameraConfig]:
    """The base and camera sections, or ConfigError naming the one that is missing."""
    if cfg.base is None:
        raise ConfigError("hardware.base", "missing: name the robot link, e.g. "
                          "{driver: api1, host: ADDRESS, port: 80} (gridbt has no default "
                          "address)")
    if cfg.camera is None:
        raise ConfigError("hardware.camera", "missing: name the camera, e.g. {driver: vapix, "
                          "url: http://ADDRESS} or {driver: rest} on a Robotino 4")
    return cfg.base, cfg.camera


def camera_url(camera: CameraConfig, base: BaseConfig | None) -> str:
    """The camera's URL: its own, or a REST camera's robot URL; ConfigError when neither."""
    if camera.url is not None:
        return camera.url
    if isinstance(base, RestConfig):
        return base.url
    raise ConfigError("hardware.camera.url", "missing: a rest camera uses hardware.base.url "
                      "only when the base is a rest robot; name the robot's URL here")


def check_placeholders(cfg: HardwareConfig) -> None:
    """Refuse the example missions' ROBOT / CAMERA stand-ins with a one-line error."""
    base, camera = require(cfg)
    checks: list[tuple[str, str, str]] = []  # key, value, what to put there
    if isinstance(base, Ea09Config):
        checks.append(("hardware.base.port", base.port.strip(), "the I/O board's serial port"))
    elif isinstance(base, Api1Config):
        checks.append(("hardware.base.host", base.host.strip(), "the robot's address"))
    else:
        checks.append(("hardware.base.url", url_host(base.url), "the robot's address"))
    if camera.url is not None:
        checks.append(("hardware.camera.url", url_host(camera.url), "the camera's address"))
    for key, value, what in checks:
        if value in PLACEHOLDERS:
            raise ConfigError(key, f"{value!r} is a placeholder: replace it with {what} "
                              f"(in the file, or --set {key}=...)")
