"""Open the real robot a mission's `hardware:` section names: EA09 base and VAPIX camera."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from gridbt.errors import ConfigError
from gridbt.hw.config import BaseConfig, CameraConfig, HardwareConfig
from gridbt.hw.ea09 import EA09Base
from gridbt.hw.interfaces import Camera, Clock, Pose, WallClock
from gridbt.hw.vapix import LatestFrameCamera, VapixCamera
from gridbt.kinematics import OmniGeometry


@dataclass
class Hardware:
    """An opened robot: base, camera and the wall clock they stamp with."""

    base: EA09Base
    camera: Camera
    clock: Clock

    def close(self) -> None:
        """Stop and close the base first (motion before pictures), then the camera."""
        try:
            self.base.close()
        finally:
            self.camera.close()

    def __iter__(self) -> Iterator[Any]:
        """`base, camera = open_hardware(mission)` also works."""
        return iter((self.base, self.camera))


def hardware_config(
    mission: Any,
    port: str | None = None,
    camera_url: str | None = None,
    user: str | None = None,
    password_env: str | None = None,
) -> HardwareConfig:
    """The mission's hardware section with command-line overrides applied and re-validated."""
    hw: HardwareConfig = getattr(mission, "hardware", None) or HardwareConfig()
    base_changes: dict[str, Any] = {"port": port} if port else {}
    cam_changes: dict[str, Any] = {k: v for k, v in (("url", camera_url), ("user", user),
                                     ("password_env", password_env)) if v}
    try:
        base = dataclasses.replace(hw.base, **base_changes)
    except ConfigError as exc:
        raise exc.under("hardware.base") from None
    try:
        camera = dataclasses.replace(hw.camera, **cam_changes)
    except ConfigError as exc:
        raise exc.under("hardware.camera") from None
    return HardwareConfig(base=base, camera=camera)


def start_pose(mission: Any) -> Pose:
    """The mission's start node and heading as a world pose (odometry starts there)."""
    x, y = mission.grid.position(mission.start.node)
    return Pose(x, y, float(mission.start.heading or 0.0))


def check_calibration(mission: Any, camera: CameraConfig) -> None:
    """Refuse a camera resolution that differs from the calibration file's."""
    from gridbt.camera import load_camera_model

    model = load_camera_model(getattr(mission, "calibration", None))
    src = getattr(mission, "calibration", None) or "the built-in lab calibration"
    try:
        check_resolution(camera, model.resolution, str(src))
    except ConfigError as exc:
        source = getattr(mission, "source", None)
        raise (exc.with_source(str(source)) if source else exc) from None


def check_resolution(camera: CameraConfig, resolution: tuple[int, int],
                     calibration_name: str = "the built-in lab calibration") -> None:
    """Refuse a camera resolution that differs from the calibration's `resolution`."""
    if tuple(resolution) != camera.size:
        w, h = resolution
        raise ConfigError("hardware.camera.resolution",
                          f"{camera.resolution} does not match the calibration "
                          f"({calibration_name} is for {w}x{h}); calibrate at "
                          f"{camera.resolution} or ask for {w}x{h}")


def open_base(cfg: BaseConfig, pose: Pose | None = None, clock: Clock | None = None) -> EA09Base:
    """The EA09 base on cfg.port."""
    return EA09Base(cfg.port, cfg.cycle_ms, clock, baudrate=cfg.baudrate,
                    watchdog_ms=cfg.watchdog_ms, silent_ms=cfg.silent_ms,
                    geometry=OmniGeometry(base_radius_mm=cfg.base_radius_mm), start_pose=pose,
                    digital_outputs=cfg.digital_outputs)


def open_camera(cfg: CameraConfig, clock: Clock | None = None) -> VapixCamera:
    """The VAPIX camera; the password comes from the environment variable cfg.password_env."""
    return VapixCamera(
        cfg.url, user=cfg.user, password=os.environ.get(cfg.password_env),
        password_env=cfg.password_env, resolution=cfg.resolution, mode=cfg.mode,
        compression=cfg.compression, fps=cfg.fps, connect_timeout_s=cfg.connect_timeout_s,
        read_timeout_s=cfg.read_timeout_s, retries=cfg.retries, backoff_s=cfg.backoff_s,
        clock=clock,
    )


def open_hardware(
    cfg: HardwareConfig,
    *,
    start_pose: Pose,
    camera_resolution: tuple[int, int],
    calibration_name: str = "the built-in lab calibration",
    clock: Clock | None = None,
    latest: bool = True,
) -> Hardware:
    """Open base and camera from the `hardware:` section; odometry starts at `start_pose`,
    the camera must deliver the calibration's `camera_resolution`; the camera grabs in the
    background (`latest`)."""
    check_resolution(cfg.camera, camera_resolution, calibration_name)
    clock = clock or WallClock()
    base = open_base(cfg.base, start_pose, clock)
    try:
        camera: Camera = open_camera(cfg.camera, clock)
        if latest:
            camera = LatestFrameCamera(camera, cfg.camera.first_frame_timeout_s)
    except BaseException:
        base.close()
        raise
    return Hardware(base, camera, clock)
