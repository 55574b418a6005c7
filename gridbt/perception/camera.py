"""CameraModel: a calibration file, pixel <-> floor point in the robot frame, resolution scaling.

Calibration convention (Caltech toolbox / OpenCV): `P_cam = R · P_pattern + T` (mm) and
`λ·(u, v, 1) = K · distort(P_cam)`, u right, v down, origin at the top-left pixel centre,
no ±1 offsets. The pattern is placed on the floor (z = 0, z up) and located from the robot
by `P_pattern = Rz(rotation) · (P_frame − origin)`, where `P_frame` is the robot point in
the file's frame: `right_forward` (the original's x right, y forward) or `rep103` (x
forward, y left). gridbt's robot frame is REP 103 (x forward, y left, z up, mm); the
conversion `x_fwd = y_orig, y_left = −x_orig` is folded into one robot -> camera transform
on load.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml

from gridbt.config import schema
from gridbt.config.schema import doc
from gridbt.config.yamlfile import read_yaml
from gridbt.errors import ConfigError, InputError

Frame = Literal["right_forward", "rep103"]

#: rep103 point -> the file's frame (x_orig = −y_left, y_orig = x_fwd).
_TO_FRAME = {
    "right_forward": np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
    "rep103": np.eye(3),
}
_ORTHO_TOL = 1e-3
_DEFAULT: list[CameraModel] = []
_UNDISTORT_ITERS = 40


def default_calibration_path() -> Path:
    """The lab camera's calibration at 160x120, shipped as package data."""
    return Path(__file__).resolve().parent.parent / "data" / "calib" / "axis207w_160x120.yaml"


def load_default() -> CameraModel:
    """The lab camera (AXIS 207W at 160x120) as a CameraModel, read once per process."""
    if not _DEFAULT:
        _DEFAULT.append(CameraModel.load(default_calibration_path()))
    return _DEFAULT[0]


def load_camera_model(path: str | Path | None = None) -> CameraModel:
    """A mission's calibration file, or the lab camera when `path` is None."""
    return load_default() if path is None else CameraModel.load(path)


def rot_z(deg: float) -> np.ndarray:
    """Rotation about z by `deg` degrees counter-clockwise."""
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class _Intrinsics:
    K: list[list[float]] = doc("3x3 camera matrix [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]")
    dist: list[float] = doc("distortion k1, k2, p1, p2[, k3[, k4, k5, k6]] (OpenCV order)", [])


@dataclass(frozen=True)
class _Extrinsics:
    R: list[list[float]] = doc("3x3 rotation, pattern -> camera")
    T: list[float] = doc("translation, pattern -> camera, mm")


@dataclass(frozen=True)
class _Pattern:
    origin_mm: tuple[float, float] = doc("pattern origin seen from the robot centre, mm")
    frame: Frame = doc("robot frame the origin is given in", "right_forward")
    rotation_deg: float = doc("P_pattern = Rz(rotation) · (P_robot − origin)", 0.0)


@dataclass(frozen=True)
class _CalibFile:
    resolution: tuple[int, int] = doc("image width and height the calibration is for, px")
    intrinsics: _Intrinsics = doc("camera matrix and distortion")
    extrinsics: _Extrinsics = doc("pattern -> camera pose")
    pattern_in_robot: _Pattern = doc("where the pattern lies, seen from the robot")
    fit: dict | None = doc("how the file was made (free form, written by `gridbt calib fit`)",
                           None)
    uncalibrated: str | None = doc(
        "set by `gridbt calib fit --origin-unknown`: why the file is not a calibration (the "
        "board's place on the floor was not measured); missions refuse such a file", None)


def _matrix(rows: Any, shape: tuple[int, ...], key: str) -> np.ndarray:
    a = np.asarray(rows, dtype=float)
    if a.shape != shape:
        raise ConfigError(key, f"expected shape {list(shape)}, got {list(a.shape)}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(key, "values must be finite")
    return a


def _distort(x: np.ndarray, y: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's radial + tangential (+ rational) distortion of normalised coordinates."""
    k1, k2, p1, p2, k3, k4, k5, k6 = d
    r2 = x * x + y * y
    radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return xd, yd


def _undistort(xd: np.ndarray, yd: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Invert `_distort` by fixed-point iteration (converges for realistic lenses)."""
    k1, k2, p1, p2, k3, k4, k5, k6 = d
    x, y = xd.copy(), yd.copy()
    for _ in range(_UNDISTORT_ITERS):
        r2 = x * x + y * y
        radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
        dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        x_new, y_new = (xd - dx) / radial, (yd - dy) / radial
        done = np.nanmax(np.abs(x_new - x) + np.abs(y_new - y), initial=0.0) < 1e-15
        x, y = x_new, y_new
        if done:
            break
    return x, y


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by `angle` (rad, right-handed) about the unit vector `axis` (Rodrigues)."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    result: np.ndarray = np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)
    return result


@dataclass(frozen=True, eq=False)
class CameraModel:
    """A calibrated camera on the robot: pixel <-> floor point (robot frame, mm)."""

    resolution: tuple[int, int]
    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    T: np.ndarray
    pattern_frame: Frame = "right_forward"
    pattern_origin_mm: tuple[float, float] = (0.0, 0.0)
    pattern_rotation_deg: float = 0.0
    fit: dict | None = None
    source: str | None = None
    uncalibrated: str | None = None
    _cache: dict = field(default_factory=dict, repr=False, compare=False)
    # derived in __post_init__ (robot <-> camera transforms, fast-path constants)
    _d8: np.ndarray = field(init=False, repr=False, compare=False)
    _R_rc: np.ndarray = field(init=False, repr=False, compare=False)
    _t_rc: np.ndarray = field(init=False, repr=False, compare=False)
    _R_cr: np.ndarray = field(init=False, repr=False, compare=False)
    _centre: np.ndarray = field(init=False, repr=False, compare=False)
    _K_inv: np.ndarray = field(init=False, repr=False, compare=False)
    _has_dist: bool = field(init=False, repr=False, compare=False)
    _M_py: tuple[tuple[float, ...], ...] = field(init=False, repr=False, compare=False)
    _c_py: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=float)
        object.__setattr__(self, "K", K)
        d = np.zeros(8)
        dist = np.asarray(self.dist, dtype=float).ravel()
        d[: dist.size] = dist
        object.__setattr__(self, "dist", dist)
        R = np.asarray(self.R, dtype=float)
        T = np.asarray(self.T, dtype=float).ravel()
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "T", T)
        origin = np.array([*self.pattern_origin_mm, 0.0])
        to_pattern = rot_z(self.pattern_rotation_deg)
        # P_cam = R · Rz · (M · P_robot − o) + T
        R_rc = R @ to_pattern @ _TO_FRAME[self.pattern_frame]
        t_rc = T - R @ to_pattern @ origin
        R_inv = np.linalg.inv(R_rc)
        centre = -R_inv @ t_rc
        derived = {
            "_d8": d, "_R_rc": R_rc, "_t_rc": t_rc, "_R_cr": R_inv, "_centre": centre,
            "_K_inv": np.linalg.inv(K), "_has_dist": bool(np.any(d != 0)),
        }
        # pixel -> robot-frame ray as plain floats: the fast path for single pixels
        derived["_M_py"] = tuple(map(tuple, (R_inv @ derived["_K_inv"]).tolist()))
        derived["_c_py"] = tuple(centre.tolist())
        for k, v in derived.items():
            object.__setattr__(self, k, v)

    # ----- loading and saving -------------------------------------------------------------
    @classmethod
    def load(cls, path: str | Path) -> CameraModel:
        """Read a calibration YAML file; malformed files raise ConfigError naming file and key."""
        path = Path(path)
        data = read_yaml(path)
        try:
            return cls.from_data(data, str(path))
        except ConfigError as exc:
            raise exc.with_source(str(path)) from None

    @classmethod
    def from_data(cls, data: Any, source: str | None = None) -> CameraModel:
        """Build from plain calibration data (the YAML layout); validates shapes and rotation."""
        f = schema.load(_CalibFile, data)
        w, h = f.resolution
        if w <= 0 or h <= 0:
            raise ConfigError("resolution", f"must be positive, got {list(f.resolution)}")
        K = _matrix(f.intrinsics.K, (3, 3), "intrinsics.K")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ConfigError("intrinsics.K", "focal lengths K[0][0] and K[1][1] must be positive")
        if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
            raise ConfigError("intrinsics.K",
                              "must look like [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
        dist = np.asarray(f.intrinsics.dist, dtype=float)
        if dist.size not in (0, 4, 5, 8):
            raise ConfigError("intrinsics.dist", f"expected 4, 5 or 8 values, got {dist.size}")
        if not np.all(np.isfinite(dist)):
            raise ConfigError("intrinsics.dist", "values must be finite")
        R = _matrix(f.extrinsics.R, (3, 3), "extrinsics.R")
        err = float(np.max(np.abs(R @ R.T - np.eye(3))))
        if err > _ORTHO_TOL or np.linalg.det(R) <= 0:
            raise ConfigError("extrinsics.R", f"is not a rotation (|R·Rᵀ − I| = {err:.2g}, "
                              f"det = {np.linalg.det(R):.4g}; tolerance {_ORTHO_TOL})")
        T = _matrix(f.extrinsics.T, (3,), "extrinsics.T")
        p = f.pattern_in_robot
        model = cls((w, h), K, dist, R, T, p.frame, p.origin_mm, p.rotation_deg, f.fit, source,
                    f.uncalibrated)
        if model.position_mm[2] <= 0:
            raise ConfigError("extrinsics", f"puts the camera {model.position_mm[2]:.1f} mm "
                              "above the floor; the pattern's z axis must point up")
        return model

    @classmethod
    def from_mount(cls, resolution: tuple[int, int], K: Any, position_mm: Any,
                   pitch_deg: float, yaw_deg: float = 0.0, dist: Any = ()) -> CameraModel:
        """A camera at `position_mm` (robot frame) looking `pitch_deg` down, `yaw_deg` left."""
        p, y = math.radians(pitch_deg), math.radians(yaw_deg)
        fwd = np.array([math.cos(p) * math.cos(y), math.cos(p) * math.sin(y), -math.sin(p)])
        right = np.array([math.sin(y), -math.cos(y), 0.0])
        R = np.vstack([right, np.cross(fwd, right), fwd])
        T = -R @ np.asarray(position_mm, dtype=float)
        return cls((int(resolution[0]), int(resolution[1])), np.asarray(K, dtype=float),
                   np.asarray(dist, dtype=float), R, T, "rep103", (0.0, 0.0), 0.0)

    def to_data(self) -> dict:
        """Plain data in the calibration file layout."""
        data: dict[str, Any] = {
            "resolution": [int(self.resolution[0]), int(self.resolution[1])],
            "intrinsics": {"K": self.K.tolist()},
            "extrinsics": {"R": self.R.tolist(), "T": self.T.tolist()},
            "pattern_in_robot": {
                "frame": self.pattern_frame,
                "origin_mm": [float(v) for v in self.pattern_origin_mm],
                "rotation_deg": float(self.pattern_rotation_deg),
            },
        }
        if self.dist.size:
            data["intrinsics"]["dist"] = self.dist.tolist()
        if self.fit is not None:
            data["fit"] = self.fit
        if self.uncalibrated is not None:
            data["uncalibrated"] = self.uncalibrated
        return data

    def save(self, path: str | Path) -> None:
        """Write the calibration file (YAML)."""
        Path(path).write_text(yaml.safe_dump(self.to_data(), sort_keys=False), encoding="utf-8")

    # ----- geometry -----------------------------------------------------------------------
    @property
    def width(self) -> int:
        """Image width, px."""
        return int(self.resolution[0])

    @property
    def height(self) -> int:
        """Image height, px."""
        return int(self.resolution[1])

    @property
    def placed(self) -> bool:
        """True unless the file is marked uncalibrated (board place on the floor unknown)."""
        return self.uncalibrated is None

    def check_pixel(self, u: float, v: float) -> None:
        """InputError unless (u, v) lies in the image (pixel centres 0..w-1, edges ±0.5)."""
        w, h = self.resolution
        if not (-0.5 <= u <= w - 0.5 and -0.5 <= v <= h - 0.5):
            where = f" of {self.source}" if self.source else ""
            raise InputError(f"pixel ({u:g}, {v:g}) is outside the {w}x{h} image{where} "
                             f"(u from -0.5 to {w - 0.5:g}, v from -0.5 to {h - 0.5:g})")

    @property
    def position_mm(self) -> np.ndarray:
        """Camera centre in the robot frame (x forward, y left, z up), mm."""
        return self._centre.copy()

    @property
    def robot_to_camera(self) -> tuple[np.ndarray, np.ndarray]:
        """(R, t) with P_cam = R · P_robot + t (robot frame REP 103, mm)."""
        return self._R_rc.copy(), self._t_rc.copy()

    def scaled_to(self, resolution: tuple[int, int]) -> CameraModel:
        """The same camera at another resolution: f scaled, c' = (c + 0.5)·s − 0.5."""
        w, h = int(resolution[0]), int(resolution[1])
        if w <= 0 or h <= 0:
            raise ValueError(f"resolution must be positive, got {resolution}")
        if (w, h) == self.resolution:
            return self
        key = ("scaled", w, h)
        if key not in self._cache:
            sx, sy = w / self.width, h / self.height
            K = self.K.copy()
            K[0, 0] *= sx
            K[0, 1] *= sx
            K[1, 1] *= sy
            K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
            K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
            self._cache[key] = CameraModel(
                (w, h), K, self.dist, self.R, self.T, self.pattern_frame,
                self.pattern_origin_mm, self.pattern_rotation_deg, self.fit, self.source,
                self.uncalibrated)
        result: CameraModel = self._cache[key]
        return result

    def moved(self, pitch_deg: float = 0.0, yaw_deg: float = 0.0, roll_deg: float = 0.0,
              shift_mm: tuple[float, float, float] = (0.0, 0.0, 0.0),
              focal_scale: float = 1.0) -> CameraModel:
        """The same camera with its mount moved: a new model (never `self`).

        `pitch_deg` tips the camera further down (about the horizontal axis across its
        view), `yaw_deg` turns it left (about the robot's vertical), `roll_deg` turns it
        clockwise as seen from behind (about its optical axis), all about the camera
        centre; `shift_mm` moves that centre (forward, left, up) in the robot frame;
        `focal_scale` multiplies the focal lengths. The simulator renders with such a
        model while the detector keeps the calibration file.
        """
        R = self._R_rc
        z = R[2]
        h = np.array([z[0], z[1], 0.0])
        h /= max(float(np.linalg.norm(h)), 1e-12)
        left = np.array([-h[1], h[0], 0.0])
        Q = _axis_rotation(left, math.radians(pitch_deg))
        Q = rot_z(yaw_deg) @ Q
        c, s = math.cos(math.radians(roll_deg)), math.sin(math.radians(roll_deg))
        roll = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        R_new = roll @ R @ Q.T
        centre = self._centre + np.asarray(shift_mm, dtype=float)
        K = self.K.copy()
        K[0, 0] *= focal_scale
        K[0, 1] *= focal_scale
        K[1, 1] *= focal_scale
        return CameraModel(self.resolution, K, self.dist, R_new, -R_new @ centre, "rep103",
                           (0.0, 0.0), 0.0, None,
                           f"{self.source or 'camera'} (moved)", self.uncalibrated)

    def project_many(self, points: np.ndarray) -> np.ndarray:
        """Robot-frame points (N,2) on the floor or (N,3) -> pixels (N,2); NaN behind the camera."""
        p = np.asarray(points, dtype=float)
        single = p.ndim == 1
        p = p.reshape(-1, p.shape[-1])
        if p.shape[1] == 2:
            p = np.column_stack([p, np.zeros(len(p))])
        cam = p @ self._R_rc.T + self._t_rc
        z = cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x, y = cam[:, 0] / z, cam[:, 1] / z
        if self._has_dist:
            x, y = _distort(x, y, self._d8)
        K = self.K
        uv = np.column_stack([K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2]])
        uv[~(z > 1e-9)] = np.nan
        return uv[0] if single else uv

    def project(self, point: Any) -> tuple[float, float] | None:
        """One robot-frame point (x, y[, z]) mm -> pixel (u, v), or None behind the camera."""
        uv = self.project_many(np.asarray(point, dtype=float).reshape(1, -1))[0]
        return None if np.isnan(uv[0]) else (float(uv[0]), float(uv[1]))

    def rays(self, uv: np.ndarray) -> np.ndarray:
        """Pixels (N,2) -> unit ray directions (N,3) in the robot frame (from the camera)."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        Ki = self._K_inv
        y = Ki[1, 1] * uv[:, 1] + Ki[1, 2]
        x = Ki[0, 0] * uv[:, 0] + Ki[0, 1] * uv[:, 1] + Ki[0, 2]
        if self._has_dist:
            x, y = _undistort(x, y, self._d8)
        d = np.column_stack([x, y, np.ones_like(x)]) @ self._R_cr.T
        result: np.ndarray = d / np.linalg.norm(d, axis=1, keepdims=True)
        return result

    def unproject_many(self, uv: np.ndarray) -> np.ndarray:
        """Pixels (N,2) -> floor points (N,2), robot frame mm; NaN where a ray misses the floor."""
        uv = np.asarray(uv, dtype=float)
        single = uv.ndim == 1
        d = self.rays(uv.reshape(-1, 2))
        c = self._centre
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = -c[2] / d[:, 2]
        ok = (d[:, 2] < -1e-12) & np.isfinite(lam) & (lam > 0)
        out = c[:2] + lam[:, None] * d[:, :2]
        out[~ok] = np.nan
        result: np.ndarray = out[0] if single else out
        return result

    def unproject(self, uv: Any) -> tuple[float, float] | None:
        """One pixel (u, v) -> floor point (x, y) mm, robot frame, or None (no floor point)."""
        if self._has_dist:
            p = self.unproject_many(np.asarray(uv, dtype=float).reshape(1, 2))[0]
            return None if np.isnan(p[0]) else (float(p[0]), float(p[1]))
        u, v = float(uv[0]), float(uv[1])
        (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = self._M_py
        dz = c0 * u + c1 * v + c2
        cx, cy, cz = self._c_py
        if not dz < -1e-12 * math.sqrt(dz * dz + 1.0):
            return None
        lam = -cz / dz
        if not (lam > 0 and math.isfinite(lam)):
            return None
        return (cx + lam * (a0 * u + a1 * v + a2), cy + lam * (b0 * u + b1 * v + b2))

    def pixel_grid(self, supersample: int = 1) -> dict[str, np.ndarray]:
        """Cached per-pixel rays and floor points at (H·s, W·s) sample positions (render, vision).

        Keys: `rays` (h,w,3) robot frame, `floor` (h,w,2) mm (NaN off the floor), `uv` (h,w,2).
        Sample (i, j) sits at pixel ((j + 0.5)/s − 0.5, (i + 0.5)/s − 0.5).
        """
        s = int(supersample)
        key = ("grid", s)
        if key not in self._cache:
            h, w = self.height * s, self.width * s
            v, u = np.mgrid[0:h, 0:w].astype(float)
            uv = np.stack([(u + 0.5) / s - 0.5, (v + 0.5) / s - 0.5], axis=-1).reshape(-1, 2)
            rays = self.rays(uv)
            floor = self.unproject_many(uv)
            grid = {"uv": uv.reshape(h, w, 2), "rays": rays.reshape(h, w, 3),
                    "floor": floor.reshape(h, w, 2)}
            for a in grid.values():
                a.setflags(write=False)
            self._cache[key] = grid
        result: dict[str, np.ndarray] = self._cache[key]
        return result
