"""Open the robot a `hardware:` section names: one of three bases and one of two cameras.

Takes the section and plain values (start pose, the calibrated image size), never a
mission. Everything that can be checked without touching the robot is checked first
(missing sections, placeholders, a camera resolution that differs from the calibration),
so a bad file is exit 2 before anything is opened.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass

from gridbt.control.kinematics import OmniGeometry
from gridbt.errors import ConfigError
from gridbt.hw.hardware import (
    Api1Config,
    BaseConfig,
    CameraConfig,
    Ea09Config,
    Geometry,
    HardwareConfig,
    RestCameraConfig,
    RestConfig,
    VapixConfig,
    camera_url,
    check_placeholders,
    geometry_numbers,
    require,
)
from gridbt.hw.interfaces import Base, Camera, Clock, Pose, WallClock


@dataclass
class Hardware:
    """An opened robot: base, camera and the wall clock they stamp with."""

    base: Base
    camera: Camera
    clock: Clock

    def close(self) -> None:
        """Stop and close the base first (motion before pictures), then the camera."""
        try:
            self.base.close()
        finally:
            self.camera.close()

    def __iter__(self) -> Iterator[Base | Camera]:
        """`base, camera = open_hardware(...)` also works."""
        return iter((self.base, self.camera))


def check_config(cfg: HardwareConfig, camera_resolution: tuple[int, int],
                 calibration_name: str = "the calibration") -> tuple[BaseConfig, CameraConfig]:
    """Both sections present, no placeholder left, the camera asked for the calibrated size."""
    base, camera = require(cfg)
    check_placeholders(cfg)
    camera_url(camera, base)  # a rest camera without a URL of its own needs a rest base
    if isinstance(camera, VapixConfig) and camera.size != tuple(camera_resolution):
        w, h = camera_resolution
        raise ConfigError("hardware.camera.resolution",
                          f"{camera.resolution} does not match the calibration "
                          f"({calibration_name} is for {w}x{h}); calibrate at "
                          f"{camera.resolution} or ask for {w}x{h}")
    return base, camera


def omni_geometry(geometry: Geometry) -> OmniGeometry:
    """The kinematics' constants for a `base.geometry` choice (encoder ticks: 2000)."""
    r, rb, gear = geometry_numbers(geometry)
    return OmniGeometry(wheel_radius_mm=r, base_radius_mm=rb, gear=gear)


def open_base(cfg: BaseConfig, start_pose: Pose | None = None,
              clock: Clock | None = None) -> Base:
    """The base for `cfg.driver`, exchanging in its background thread once this returns."""
    if isinstance(cfg, Ea09Config):
        from gridbt.hw.drivers.ea09_serial import EA09Base

        return EA09Base(cfg.port, cfg.cycle_ms, clock, baudrate=cfg.baudrate,
                        watchdog_ms=cfg.watchdog_ms, silent_ms=cfg.silent_ms,
                        hold_ms=cfg.hold_ms,
                        geometry=omni_geometry(cfg.geometry),
                        start_pose=start_pose, digital_outputs=cfg.digital_outputs)
    if isinstance(cfg, Api1Config):
        from gridbt.hw.drivers.api1 import Api1Base

        return Api1Base(cfg.host, cfg.port, cfg.cycle_ms, clock, watchdog_ms=cfg.watchdog_ms,
                        silent_ms=cfg.silent_ms, connect_timeout_ms=cfg.connect_timeout_ms,
                        geometry=omni_geometry(cfg.geometry),
                        start_pose=start_pose, digital_outputs=cfg.digital_outputs)
    if isinstance(cfg, RestConfig):
        from gridbt.hw.drivers.rest import RestBase

        return RestBase(cfg.url, cycle_ms=cfg.cycle_ms, power_period_ms=cfg.power_period_ms,
                        timeout_ms=cfg.timeout_ms, watchdog_ms=cfg.watchdog_ms,
                        silent_ms=cfg.silent_ms, ir_units=cfg.ir_units, sid=cfg.sid,
                        clock=clock, start_pose=start_pose,
                        geometry=omni_geometry(cfg.geometry))
    raise ConfigError("hardware.base.driver", f"unknown driver {cfg!r}")


def stream_fps(cfg: VapixConfig, control_hz: float | None) -> int:
    """The MJPEG rate to ask for: `fps` when set, else the control rate (1-30 frames/s)."""
    if cfg.fps is not None:
        return cfg.fps
    return max(1, min(30, round(control_hz or 10.0)))


def open_camera(cfg: CameraConfig, *, base: BaseConfig | None, size: tuple[int, int],
                calibration_name: str = "the calibration",
                clock: Clock | None = None, control_hz: float | None = None) -> Camera:
    """The camera for `cfg.driver` (blocking `grab()`); a VAPIX password comes from the
    environment variable `cfg.password_env`; an MJPEG stream runs at `cfg.fps` or else
    at the control rate `control_hz`."""
    if isinstance(cfg, VapixConfig):
        from gridbt.hw.drivers.vapix import VapixCamera

        return VapixCamera(
            cfg.url, user=cfg.user, password=os.environ.get(cfg.password_env),
            password_env=cfg.password_env, resolution=cfg.resolution, mode=cfg.mode,
            compression=cfg.compression, fps=stream_fps(cfg, control_hz),
            connect_timeout_s=cfg.connect_timeout_s,
            read_timeout_s=cfg.read_timeout_s, frame_timeout_s=cfg.frame_timeout_s,
            retries=cfg.retries, backoff_s=cfg.backoff_s, allow_basic=cfg.allow_basic,
            clock=clock,
        )
    if isinstance(cfg, RestCameraConfig):
        from gridbt.hw.drivers.rest import RestCamera

        sid = base.sid if isinstance(base, RestConfig) else "gridbt"
        return RestCamera(camera_url(cfg, base), size=size, timeout_s=cfg.timeout_s,
                          retries=cfg.retries, backoff_s=cfg.backoff_s, sid=sid, clock=clock,
                          calibration_name=calibration_name)
    raise ConfigError("hardware.camera.driver", f"unknown driver {cfg!r}")


def open_hardware(
    cfg: HardwareConfig,
    *,
    start_pose: Pose,
    camera_resolution: tuple[int, int],
    calibration_name: str = "the calibration",
    clock: Clock | None = None,
    latest: bool = True,
    control_hz: float | None = None,
) -> Hardware:
    """Open base and camera; the camera grabs in the background (`latest`) so `grab()`
    returns the newest frame without blocking the tick; a VAPIX stream runs at the control
    rate `control_hz` unless its `fps` is set."""
    from gridbt.hw.drivers.latest import LatestFrameCamera

    base_cfg, cam_cfg = check_config(cfg, camera_resolution, calibration_name)
    clock = clock or WallClock()
    base = open_base(base_cfg, start_pose, clock)
    try:
        size = (int(camera_resolution[0]), int(camera_resolution[1]))
        camera: Camera = open_camera(cam_cfg, base=base_cfg, size=size,
                                     calibration_name=calibration_name, clock=clock,
                                     control_hz=control_hz)
        if latest:
            max_age = cam_cfg.frame_timeout_s if isinstance(cam_cfg, VapixConfig) \
                else cam_cfg.timeout_s
            camera = LatestFrameCamera(camera, cam_cfg.first_frame_timeout_s, max_age)
    except BaseException:
        base.close()
        raise
    return Hardware(base, camera, clock)
