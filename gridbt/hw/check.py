"""`gridbt hw check`: open what a `hardware:` section names, read every sensor once, time the
camera; `--raw` lays one reply out field by field; `--wheels` turns each wheel alone and
compares the signs the robot reports with the command.
"""

from __future__ import annotations

import statistics
import struct
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import cv2

from gridbt.errors import HardwareError
from gridbt.hw.drivers import ea09
from gridbt.hw.factory import check_config, open_base, open_camera
from gridbt.hw.hardware import BaseConfig, CameraConfig, HardwareConfig, describe_geometry
from gridbt.hw.interfaces import Pose


@dataclass
class CheckResult:
    """What answered and what did not; `failed` names the parts that did not."""

    base: dict[str, Any] = field(default_factory=dict)
    camera: dict[str, Any] = field(default_factory=dict)
    failed: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when the base and the camera both answered."""
        return not self.failed

    def to_json(self) -> dict[str, Any]:
        """Plain data for `--json`."""
        return {"ok": self.ok, "base": self.base, "camera": self.camera, "failed": self.failed}


def _round(values: Any, nd: int = 3) -> list[float]:
    return [round(float(v), nd) for v in values]


def raw_lines(base: Any) -> list[str]:
    """One reply laid out: every decoded field beside its offset (board links), or each
    endpoint's body as received (REST)."""
    lines: list[str] = []
    payload = getattr(base, "last_status_payload", None)
    if payload is not None:
        rate = struct.unpack_from("<H", payload, 0)[0]
        info = getattr(base, "info", None)
        if info is not None:
            lines.append(f"Info (id 6): {info.text!r}, passive {int(info.passive)}")
        lines.append("IOStatus (id 1, 141 bytes):")
        lines.append(f"  +0    {payload[0:2].hex(' '):<12} board link rate      {rate} Hz")
        lines.append("  +2    (the 101-byte reply frame below)")
        lines.append(f"  +121  {payload[121:122].hex(' '):<12} passive mode         "
                     f"{payload[121]}")
        for off, name, unit in ((122, "robot odometry x", "mm"), (126, "robot odometry y", "mm"),
                                (130, "robot odometry phi", "°")):
            value = struct.unpack_from("<f", payload, off)[0]
            lines.append(f"  +{off:<4d} {payload[off:off + 4].hex(' '):<12} {name:<20} "
                         f"{value:.1f} {unit}")
    frame = getattr(base, "last_reply_bytes", None)
    if frame is not None:
        lines.append("reply frame (101 bytes):")
        for offset, hexed, name, value in ea09.describe_reply(frame):
            lines.append(f"  {offset:3d}  {hexed:<12} {name:<24} {value}")
        return lines
    for path, body in sorted(getattr(base, "raw", {}).items()):
        lines.append(f"GET {path}: {body.strip()[:300]}")
    for name, text in sorted(getattr(base, "versions", {}).items()):
        lines.append(f"GET /data/{name}: {text}")
    return lines


def check_base(cfg: BaseConfig, start_pose: Pose | None = None, sample_s: float = 0.3,
               raw: bool = False) -> dict[str, Any]:
    """Open the base (no motion), let it exchange for `sample_s`, report its readings."""
    out: dict[str, Any] = {"driver": cfg.driver, "link": cfg.link,
                           "geometry": describe_geometry(cfg.geometry)}
    try:
        base: Any = open_base(cfg, start_pose)  # the check reads driver counters too
    except HardwareError as exc:
        out["error"] = str(exc)
        return out
    try:
        time.sleep(sample_s)
        f = base.read()
        x = f.extra
        out.update(battery_v=round(f.battery_v, 2), bumper=f.bumper,
                   distances_m=_round(f.distances_m), frames_ok=base.frames_ok,
                   frames_bad=base.bad_frames)
        if "current_a" in x and x["current_a"] == x["current_a"]:
            out["current_a"] = round(x["current_a"], 3)
        if "firmware" in x:
            out["firmware"] = x["firmware"]
        if getattr(base, "info", None) is not None:
            out["info"] = base.info.text
        if "versions" in x:
            out["controller"] = x["versions"]
        if "distances_raw" in x:
            out["distances_raw"] = list(x["distances_raw"])
            out["ir_units"] = x["ir_units"]
        if "ext_power" in x:   # a Robotino 4's power management and its first charger
            out["power"] = {"ext_power": x["ext_power"], "num_chargers": x["num_chargers"],
                            "charger0": x["charger0"]}
        if "distances_v" in x:
            out["distances_v"] = _round(x["distances_v"])
        if raw:
            out["raw"] = raw_lines(base)
    except HardwareError as exc:
        out["error"] = str(exc)
    finally:
        base.close()
    return out


def check_camera(cfg: CameraConfig, base: BaseConfig | None, size: tuple[int, int],
                 calibration_name: str = "the calibration", frames: int = 10,
                 save: str | Path | None = None,
                 control_hz: float | None = None) -> dict[str, Any]:
    """Open the camera, grab `frames` frames, report size and capture latency, save one."""
    out: dict[str, Any] = {"driver": cfg.driver,
                           "url": cfg.url or getattr(base, "url", None),
                           "mode": getattr(cfg, "mode", "jpeg"),
                           "asked": f"{size[0]}x{size[1]}"}
    try:
        cam: Any = open_camera(cfg, base=base, size=size, calibration_name=calibration_name,
                               control_hz=control_hz)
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
        if getattr(cam, "mode", None) == "mjpeg":
            out.update(fps=cam.fps, vapix=cam.vapix_version)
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


def check_hardware(cfg: HardwareConfig, *, start_pose: Pose | None = None,
                   camera_resolution: tuple[int, int], calibration_name: str = "the calibration",
                   frames: int = 10, save: str | Path | None = None,
                   raw: bool = False, control_hz: float | None = None) -> CheckResult:
    """Check the base, then the camera (both, even when the first fails)."""
    base_cfg, cam_cfg = check_config(cfg, camera_resolution, calibration_name)  # exit 2 first
    result = CheckResult()
    result.base = check_base(base_cfg, start_pose, raw=raw)
    if "error" in result.base:
        result.failed.append("robot base")
    result.camera = check_camera(cam_cfg, base_cfg, tuple(camera_resolution),  # type: ignore[arg-type]
                                 calibration_name, frames, save, control_hz)
    if "error" in result.camera:
        result.failed.append("camera")
    return result


# ----- --wheels ---------------------------------------------------------------------------
@dataclass
class WheelResult:
    """One wheel driven alone: what was asked and what the robot reported."""

    wheel: int
    command_rpm: float
    velocity_rpm: float          # median reported speed of this wheel while driven
    position_change: float       # encoder change (velocity sense), ticks
    others_rpm: float            # largest speed reported by the other two wheels
    stopped: str | None = None   # "bumper" or "key" when cut short

    @property
    def velocity_agrees(self) -> bool:
        """The reported speed has the command's sign and at least a fifth of its size."""
        return self.velocity_rpm * self.command_rpm >= 0.2 * self.command_rpm ** 2

    @property
    def position_agrees(self) -> bool:
        """The encoder moved the command's way, by at least 50 ticks."""
        return self.position_change * self.command_rpm > 0 and abs(self.position_change) >= 50

    @property
    def ok(self) -> bool:
        """Both agree and the wheel was not stopped early."""
        return self.stopped is None and self.velocity_agrees and self.position_agrees

    def to_json(self) -> dict[str, Any]:
        """Plain data, verdicts included."""
        return {**asdict(self), "velocity_agrees": self.velocity_agrees,
                "position_agrees": self.position_agrees, "ok": self.ok}


def check_wheels(cfg: BaseConfig, start_pose: Pose | None = None, *, rpm: float = 300.0,
                 seconds: float = 1.0, settle_s: float = 0.3,
                 should_stop: Callable[[], bool] = lambda: False) -> list[WheelResult]:
    """Turn each wheel alone at `rpm` for `seconds` (the bumper or `should_stop()` ends it),
    then report per wheel the sign of the speed and of the encoder change. Always stops."""
    base: Any = open_base(cfg, start_pose)  # set_motor_rpm: the EA09 driver's own
    results: list[WheelResult] = []
    try:
        for i in range(3):
            cmd = [0.0, 0.0, 0.0]
            cmd[i] = rpm
            before = base.read().extra["motor_ticks"][i]
            speeds: list[float] = []
            others = 0.0
            stopped = None
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                base.set_motor_rpm(*cmd)
                f = base.read()
                if f.bumper:
                    stopped = "bumper"
                elif should_stop():
                    stopped = "key"
                if stopped:
                    break
                speeds.append(float(f.extra["motor_rpm"][i]))
                others = max(others, *(abs(float(f.extra["motor_rpm"][j]))
                                       for j in range(3) if j != i))
                time.sleep(0.02)
            base.stop()
            time.sleep(settle_s)  # let the wheel come to rest before reading where it got to
            after = base.read().extra["motor_ticks"][i]
            half = speeds[len(speeds) // 2:] or [0.0]
            results.append(WheelResult(i, rpm, float(statistics.median(half)),
                                       float(after - before), others, stopped))
            if stopped:
                break
    finally:
        base.stop()
        base.close()
    return results
