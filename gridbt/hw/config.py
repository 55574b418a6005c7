"""Mission section `hardware:`: the I/O board and the camera of a real Robotino.

The camera password never appears here: `password_env` names the environment variable
that holds it, and the file may not carry credentials in the URL either.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Literal
from urllib.parse import urlsplit

from gridbt.errors import ConfigError
from gridbt.schema import doc

_RESOLUTION = re.compile(r"^\s*(\d+)\s*x\s*(\d+)\s*$")
_ENV_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def parse_resolution(text: str, key: str = "resolution") -> tuple[int, int]:
    """'160x120' → (160, 120); ConfigError naming `key` otherwise."""
    m = _RESOLUTION.match(text)
    if not m or int(m.group(1)) <= 0 or int(m.group(2)) <= 0:
        raise ConfigError(key, f"{text!r} is not a resolution like 160x120")
    return int(m.group(1)), int(m.group(2))


@dataclass(frozen=True)
class BaseConfig:
    """`hardware.base`: the EA09 I/O board on a serial port."""

    driver: Literal["ea09"] = doc("I/O board driver (the Robotino's EA09)", "ea09")
    port: str = doc("serial port of the I/O board", "/dev/ttyS0")
    cycle_ms: float = doc("exchange period, ms", 20.0, gt=0, le=200)
    baudrate: int = doc("serial speed (the board speaks 115200 8N1)", 115200, gt=0)
    watchdog_ms: float = doc("zero the motors when set_velocity is older than this, ms",
                             250.0, gt=0, le=2000)
    silent_ms: float = doc("fail when no valid reply came for this long, ms", 500.0, gt=0,
                           le=10000)
    base_radius_mm: float = doc("robot centre to wheel, mm (older firmware: 125)", 132.0, gt=0)
    digital_outputs: int = doc("digital outputs 0-7 as a bit mask", 0, ge=0, le=255)

    def __post_init__(self) -> None:
        if not self.port.strip():
            raise ConfigError("port", "empty serial port name")
        if self.silent_ms < 2 * self.cycle_ms:
            raise ConfigError("silent_ms",
                              f"must be at least two cycles ({2 * self.cycle_ms:g} ms)")


@dataclass(frozen=True)
class CameraConfig:
    """`hardware.camera`: the AXIS camera over VAPIX HTTP."""

    driver: Literal["vapix"] = doc("camera driver (AXIS VAPIX over HTTP)", "vapix")
    url: str = doc("camera base URL (no credentials in it)", "http://192.168.1.114")
    user: str | None = doc("user name for Basic/Digest auth (none: no credentials)", "root")
    password_env: str = doc("environment variable holding the camera password",
                            "GRIDBT_CAMERA_PASSWORD")
    resolution: str = doc("image size asked for; must match the calibration", "160x120")
    mode: Literal["bmp", "jpeg", "mjpeg"] = doc("snapshots as BMP or JPEG, or an MJPEG stream",
                                                "bmp")
    compression: int | None = doc("JPEG/MJPEG compression 0-100 (camera default if unset)",
                                  None, ge=0, le=100)
    fps: int = doc("MJPEG frame rate asked for", 10, gt=0, le=30)
    connect_timeout_s: float = doc("TCP connect timeout, s", 2.0, gt=0, le=60)
    read_timeout_s: float = doc("read timeout per response, s", 2.0, gt=0, le=60)
    retries: int = doc("extra attempts after a timeout, 5xx or corrupt image", 2, ge=0, le=10)
    backoff_s: float = doc("wait before the first retry, doubled each time, s", 0.1, ge=0, le=10)
    first_frame_timeout_s: float = doc("how long the background grabber waits for frame one, s",
                                       5.0, gt=0, le=60)

    def __post_init__(self) -> None:
        parse_resolution(self.resolution)
        parts = urlsplit(self.url)
        if parts.scheme not in ("http", "https") or not parts.hostname:
            raise ConfigError("url", f"{self.url!r} is not an http:// URL with a host")
        if parts.username or parts.password:
            raise ConfigError("url", "no credentials in the URL: set `user` and put the "
                              "password in the environment variable named by password_env")
        if not _ENV_NAME.match(self.password_env):
            raise ConfigError("password_env", f"{self.password_env!r} is not an environment "
                              "variable name")

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the configured resolution."""
        return parse_resolution(self.resolution)


@dataclass(frozen=True)
class HardwareConfig:
    """Mission section `hardware:` (used when `robot: robotino`)."""

    base: BaseConfig = field(default_factory=BaseConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
