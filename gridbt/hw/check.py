"""`gridbt hw check`: open what a mission names, read every sensor once, time the camera."""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2

from gridbt.errors import HardwareError
from gridbt.hw.factory import check_calibration, hardware_config, open_base, open_camera, start_pose


@dataclass
class CheckResult:
    """What answered and what did not; `failed` names the parts that did not."""

    base: dict[str, Any] = field(default_factory=dict)
    camera: dict[str, Any] = field(default_factory=dict)
    failed: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when the board and the camera both answered."""
        return not self.failed

    def to_json(self) -> dict[str, Any]:
        """Plain data for `--json`."""
        return {"ok": self.ok, "base": self.base, "camera": self.camera, "failed": self.failed}


def check_base(mission: Any, port: str | None = None, sample_s: float = 0.3) -> dict[str, Any]:
    """Open the I/O board (no motion), let it exchange for `sample_s`, report its readings."""
    cfg = hardware_config(mission, port=port).base
    out: dict[str, Any] = {"port": cfg.port}
    try:
        base = open_base(cfg, start_pose(mission))
    except HardwareError as exc:
        out["error"] = str(exc)
        return out
    try:
        time.sleep(sample_s)
        f = base.read()
        out.update(
            firmware=f.extra.get("firmware"), battery_v=round(f.battery_v, 2),
            current_a=round(f.extra.get("current_a", 0.0), 3), bumper=f.bumper,
            distances_m=[round(d, 3) for d in f.distances_m],
            frames_ok=base.frames_ok, frames_bad=base.bad_frames,
        )
    except HardwareError as exc:
        out["error"] = str(exc)
    finally:
        base.close()
    return out


def check_camera(mission: Any, camera_url: str | None = None, user: str | None = None,
                 password_env: str | None = None, frames: int = 10,
                 save: str | Path | None = None) -> dict[str, Any]:
    """Open the camera, grab `frames` frames, report size and capture latency, save one."""
    cfg = hardware_config(mission, camera_url=camera_url, user=user,
                          password_env=password_env).camera
    out: dict[str, Any] = {"url": cfg.url, "mode": cfg.mode, "asked": cfg.resolution}
    try:
        cam = open_camera(cfg)
    except HardwareError as exc:
        out["error"] = str(exc)
        return out
    try:
        out["auth"] = cam.auth_scheme
        if cam.reported_size:
            out["resolution"] = f"{cam.reported_size[0]}x{cam.reported_size[1]}"
        latencies, frame = [], None
        for _ in range(max(1, frames)):
            t0 = time.monotonic()
            frame = cam.grab()
            latencies.append(time.monotonic() - t0)
        assert frame is not None
        h, w = frame.image.shape[:2]
        out.update(resolution=f"{w}x{h}", frames=len(latencies),
                   latency_median_ms=round(statistics.median(latencies) * 1000.0, 1),
                   latency_max_ms=round(max(latencies) * 1000.0, 1))
        if save:
            if not cv2.imwrite(str(save), frame.image):
                out["error"] = f"cannot write the frame to {save}"
            else:
                out["saved"] = str(save)
    except HardwareError as exc:
        out["error"] = str(exc)
    finally:
        cam.close()
    return out


def check_hardware(mission: Any, *, port: str | None = None, camera_url: str | None = None,
                   user: str | None = None, password_env: str | None = None, frames: int = 10,
                   save: str | Path | None = None) -> CheckResult:
    """Check the board, then the camera (both, even when the first fails)."""
    cfg = hardware_config(mission, port, camera_url, user, password_env)
    check_calibration(mission, cfg.camera)  # a file inconsistency: exit 2 before opening
    result = CheckResult()
    result.base = check_base(mission, port)
    if "error" in result.base:
        result.failed.append("I/O board")
    result.camera = check_camera(mission, camera_url, user, password_env, frames, save)
    if "error" in result.camera:
        result.failed.append("camera")
    return result
