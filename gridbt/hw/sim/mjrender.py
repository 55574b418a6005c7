"""`sim.renderer: mujoco`: the camera frames rendered by MuJoCo, an image formation gridbt
did not write.

The scene is built once from what the simulator laid on the floor: a tiled floor (its
texture made here: tiles, grout, terrazzo chips), every tape piece as a thin box (the
simulator's wavy pieces, cut to 30 mm patches that carry the tape's fade), so crossings
are where pieces overlap, the red clutter, the node markers (paper planes textured with
their codes), the obstacles (boxes and cylinders, moved away while absent), a directional
light that casts shadows (the `floor.shadows` patches are discs high above the camera's
view whose shadow falls on the floor) and ceiling lamps whose highlights the glossy floor
shows. The camera is put at the simulator's TRUE camera pose (the calibration moved by the
`sim.camera` mount errors) for the robot's pose at each frame; the body's motion stays
gridbt's.

Intrinsics: MuJoCo renders a square-pixel pinhole; the true camera's K and distortion are
applied by resampling (cv2.remap) from a pinhole render that covers the whole field of
view, at twice the output resolution and then area-averaged, so each output pixel gets
the rays the real lens would give it. A moving robot is rendered at several instants
(rolling shutter: top, middle and bottom rows; exposure: two taps each) and blended. What
the sensor does after that (noise, white balance, JPEG) is `gridbt.hw.sim.optics`, the
same for both renderers.

Headless OpenGL: MUJOCO_GL as set, else EGL when a probe (a subprocess, once per process)
can open a context, else OSMesa (Debian `libosmesa6`). Without the `mujoco` package the
error names the extra: `pip install 'gridbt[mujoco]'`.
"""

from __future__ import annotations

import functools
import math
import os
import subprocess
import sys
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from gridbt.errors import ConfigError
from gridbt.hw.interfaces import Pose
from gridbt.hw.sim.optics import finish_frame
from gridbt.hw.sim.settings import FloorSpec, Obstacle
from gridbt.perception.camera import CameraModel
from gridbt.world.markers import PlacedMarker, marker_bitmap

_F = np.float32
#: supersampling of the output image (the pinhole render is this much finer)
SUPERSAMPLE = 2
#: tape patches carry the fade (the gridbt renderer's patch size)
FADE_PATCH_MM = 30.0
#: most tape pieces in a scene; longer pieces beyond it
MAX_PIECES = 12000
#: ceiling lamps in the scene, and how many (the nearest the camera) light a frame: each
#: lit lamp costs a software rasteriser about as much as the rest of the frame
MAX_LAMPS, LIT_LAMPS = 24, 2
_PROBE = ("import mujoco, sys; c = mujoco.GLContext(16, 16); c.make_current(); c.free(); "
          "sys.exit(0)")
INSTALL_HINT = "sim.renderer: mujoco needs the MuJoCo renderer: pip install 'gridbt[mujoco]'"


@functools.lru_cache(maxsize=1)
def gl_backend() -> str:
    """The headless GL MuJoCo uses: MUJOCO_GL, else egl if a context opens, else osmesa."""
    chosen = os.environ.get("MUJOCO_GL")
    if chosen:
        return chosen
    env = {**os.environ, "MUJOCO_GL": "egl"}
    env.pop("PYOPENGL_PLATFORM", None)
    try:
        ok = subprocess.run([sys.executable, "-c", _PROBE], env=env, timeout=60,
                            capture_output=True).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        ok = False
    return "egl" if ok else "osmesa"


def load_mujoco() -> Any:
    """Import mujoco with a headless GL chosen (one ConfigError line when it is missing)."""
    backend = gl_backend()
    os.environ.setdefault("MUJOCO_GL", backend)
    try:
        import mujoco
    except ImportError:
        raise ConfigError("sim.renderer", INSTALL_HINT.removeprefix("sim.renderer: ")
                          ) from None
    return mujoco


# ----- the scene ------------------------------------------------------------------------------
def _rgba(bgr: Sequence[float], alpha: float = 1.0) -> str:
    return f"{bgr[2] / 255:.4f} {bgr[1] / 255:.4f} {bgr[0] / 255:.4f} {alpha:g}"


def _floor_texture(floor: FloorSpec, px: int = 512) -> np.ndarray:
    """One floor tile as an RGB image: chips on the tile colour, grout along its edges
    (numpy only: the texture is drawn once, MuJoCo maps and filters it)."""
    rng = np.random.default_rng(floor.seed)
    chips = max(1, int(round(floor.tile_mm / floor.speckle_mm)))
    r = rng.random((chips, chips))
    tile, dark, grey = (np.asarray(c, dtype=float) for c in
                        (floor.tile_bgr, floor.dark_bgr, floor.grey_bgr))
    cells = np.where((r < floor.speckle_dark)[..., None], dark,
                     np.where((r < floor.speckle_dark + floor.speckle_grey)[..., None], grey, tile))
    img = cv2.resize(cells.astype(np.float32), (px, px), interpolation=cv2.INTER_NEAREST)
    g = max(1, int(round(floor.grout_mm / 2 / floor.tile_mm * px)))
    grout = np.asarray(floor.grout_bgr, dtype=np.float32)
    img[:g], img[-g:], img[:, :g], img[:, -g:] = grout, grout, grout, grout
    return np.ascontiguousarray(np.clip(img, 0, 255).astype(np.uint8)[..., ::-1])


def _png(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    assert ok
    return bytes(buf)


def _tape_pieces(tape: np.ndarray, floor: FloorSpec, gaps: Sequence[np.ndarray]
                 ) -> list[tuple[float, float, float, float, float]]:
    """(cx, cy, length, angle, fade) of the tape patches, mm / rad; none inside a gap."""
    segs = np.asarray(tape, dtype=float).reshape(-1, 2, 2)
    lengths = np.hypot(*(segs[:, 1] - segs[:, 0]).T)
    patch = max(FADE_PATCH_MM, float(lengths.sum()) / MAX_PIECES) if floor.tape_fade > 0 \
        else 1e9
    rng = np.random.default_rng(floor.seed ^ 0x7A9E)
    polys = [np.asarray(g, dtype=np.float32).reshape(-1, 2) for g in gaps]
    out = []
    for (a, b), length in zip(segs, lengths, strict=True):
        if length <= 0:
            continue
        n = max(1, int(math.ceil(length / patch)))
        angle = math.atan2(b[1] - a[1], b[0] - a[0])
        for i in range(n):
            c = a + (b - a) * ((i + 0.5) / n)
            if any(len(p) >= 3 and cv2.pointPolygonTest(p, (float(c[0]), float(c[1])),
                                                        False) >= 0 for p in polys):
                continue
            fade = floor.tape_fade * (0.5 + rng.random()) if floor.tape_fade > 0 else 0.0
            out.append((float(c[0]), float(c[1]), float(length / n), angle, min(fade, 1.0)))
    return out


def _quat_z(angle: float) -> str:
    return f"{math.cos(angle / 2):.6f} 0 0 {math.sin(angle / 2):.6f}"


class MujocoFloor:
    """The floor as a MuJoCo scene and a camera on it: `render_view` with the signature of
    `gridbt.hw.sim.render.render_view` (the floor and the tape were fixed when it was built)."""

    def __init__(self, floor: FloorSpec, tape: np.ndarray, *,
                 gaps: Sequence[np.ndarray] = (), obstacles: Sequence[Obstacle] = (),
                 markers: Sequence[PlacedMarker] = (), extent_mm: tuple[float, ...] | None = None
                 ) -> None:
        self._mj = load_mujoco()
        self.floor = floor
        self.obstacles = list(obstacles)
        xml, assets = self._xml(floor, tape, gaps, markers, extent_mm)
        try:
            self.model = self._mj.MjModel.from_xml_string(xml, assets)
        except ValueError as exc:
            raise ConfigError("sim.renderer", f"MuJoCo refused the scene: {exc}") from None
        self.data = self._mj.MjData(self.model)
        self._mj.mj_forward(self.model, self.data)
        self._cam = self.model.camera("eye").id
        self._obstacle_geoms = [self.model.geom(f"obstacle{i}").id
                                for i in range(len(self.obstacles))]
        self._obstacle_z = [float(self.model.geom_pos[g][2]) for g in self._obstacle_geoms]
        self._renderers: dict[tuple[int, int], Any] = {}
        self._maps: dict[CameraModel, tuple[np.ndarray, np.ndarray, tuple[int, int], float]] = {}
        self._lamps = [self.model.light(f"lamp{i}").id for i in range(len(self._lamp_xy))]
        self._moving = [i for i, sh in enumerate(floor.shadows) if any(sh.velocity_mm_s)]
        self.rendered = 0

    # ----- building --------------------------------------------------------------------
    def _xml(self, floor: FloorSpec, tape: np.ndarray, gaps: Sequence[np.ndarray],
             markers: Sequence[PlacedMarker], extent: tuple[float, ...] | None
             ) -> tuple[str, dict[str, bytes]]:
        pts = np.asarray(tape, dtype=float).reshape(-1, 2)
        if extent is None:
            lo = pts.min(axis=0) if len(pts) else np.zeros(2)
            hi = pts.max(axis=0) if len(pts) else np.zeros(2)
            extent = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
        x0, y0, x1, y1 = extent
        margin = 3000.0
        cx, cy = (x0 + x1) / 2000, (y0 + y1) / 2000
        hx, hy = (x1 - x0 + 2 * margin) / 2000, (y1 - y0 + 2 * margin) / 2000
        m = 0.001
        shadow_depth = float(np.mean([s.depth for s in floor.shadows])) if floor.shadows \
            else 0.45
        ambient = 1.0 - shadow_depth
        assets = {"floor.png": _png(_floor_texture(floor))}
        geoms = []
        for k, (px, py, length, angle, fade) in enumerate(_tape_pieces(tape, floor, gaps)):
            col = (1 - fade) * np.asarray(floor.tape_bgr) + fade * np.asarray(floor.tile_bgr)
            z = 0.2 + 0.02 * (k % 5)
            geoms.append(
                f'<geom type="box" pos="{px * m:.5f} {py * m:.5f} {z * m:.6f}" '
                f'quat="{_quat_z(angle)}" size="{length / 2 * m:.5f} '
                f'{floor.tape_width_mm / 2 * m:.5f} {0.1 * m:.6f}" rgba="{_rgba(col)}" '
                f'material="tape"/>')
        for k, item in enumerate(floor.red_clutter):
            col = _rgba(item.colour)
            if item.kind == "cable":
                p = np.asarray(item.points_mm, dtype=float) * m
                for a, b in zip(p[:-1], p[1:], strict=True):
                    geoms.append(f'<geom type="capsule" fromto="{a[0]:.5f} {a[1]:.5f} '
                                 f'{item.width_mm / 2 * m:.5f} {b[0]:.5f} {b[1]:.5f} '
                                 f'{item.width_mm / 2 * m:.5f}" size="{item.width_mm / 2 * m:.5f}" '
                                 f'rgba="{col}"/>')
                continue
            assert item.at_mm is not None
            if item.kind == "tile":
                t = floor.tile_mm
                bx = (math.floor(item.at_mm[0] / t) + 0.5) * t
                by = (math.floor(item.at_mm[1] / t) + 0.5) * t
                sx = sy = (t - floor.grout_mm) / 2
                angle = 0.0
            else:
                bx, by = item.at_mm
                sx, sy = item.size_mm[0] / 2, item.size_mm[1] / 2
                angle = math.radians(item.angle_deg)
            geoms.append(f'<geom name="clutter{k}" type="box" pos="{bx * m:.5f} {by * m:.5f} '
                         f'{0.15 * m:.6f}" quat="{_quat_z(angle)}" size="{sx * m:.5f} '
                         f'{sy * m:.5f} {0.1 * m:.6f}" rgba="{col}"/>')
        materials = []
        for k, mk in enumerate(markers):
            tex = f"marker{k}.png"
            bmp = marker_bitmap(mk.dictionary, mk.id, 16)
            grey = (bmp * 225.0 + (1 - bmp) * 28.0).astype(np.uint8)
            assets[tex] = _png(np.repeat(grey[..., None], 3, axis=2))
            half = mk.side_mm / 2 * bmp.shape[0] / (bmp.shape[0] - 2 * 16) * m
            materials.append(f'<texture name="marker{k}" type="2d" file="{tex}"/>'
                             f'<material name="marker{k}" texture="marker{k}" specular="0.05"/>')
            geoms.append(f'<geom name="marker{k}" type="plane" pos="{mk.centre_mm[0] * m:.5f} '
                         f'{mk.centre_mm[1] * m:.5f} {0.45 * m:.6f}" '
                         f'quat="{_quat_z(math.radians(mk.angle_deg))}" '
                         f'size="{half:.5f} {half:.5f} 0.01" material="marker{k}"/>')
        for k, ob in enumerate(self.obstacles):
            ox, oy = ob.center_mm[0] * m, ob.center_mm[1] * m
            col = _rgba(floor.obstacle_bgr)
            if ob.shape == "cylinder":
                assert ob.radius_mm is not None
                geoms.append(f'<geom name="obstacle{k}" type="cylinder" pos="{ox:.5f} {oy:.5f} '
                             f'0.2" size="{ob.radius_mm * m:.5f} 0.2" rgba="{col}"/>')
            else:
                assert ob.size_mm is not None
                geoms.append(f'<geom name="obstacle{k}" type="box" pos="{ox:.5f} {oy:.5f} 0.2" '
                             f'size="{ob.size_mm[0] / 2 * m:.5f} {ob.size_mm[1] / 2 * m:.5f} 0.2" '
                             f'rgba="{col}"/>')
        for k, sh in enumerate(floor.shadows):
            geoms.append(f'<body name="shade{k}" mocap="true" pos="{sh.center_mm[0] * m:.5f} '
                         f'{sh.center_mm[1] * m:.5f} 1.6"><geom type="cylinder" size='
                         f'"{sh.radius_mm * m:.4f} 0.005" rgba="0.2 0.2 0.2 1" '
                         f'contype="0" conaffinity="0"/></body>')
        lamps: list[str] = []
        self._lamp_xy: list[tuple[float, float]] = []
        sx, sy = floor.lamp_spacing_mm
        for ix in range(int(math.floor(x0 / sx)), int(math.floor(x1 / sx)) + 1):
            for iy in range(int(math.floor(y0 / sy)), int(math.floor(y1 / sy)) + 1):
                if len(lamps) < MAX_LAMPS:
                    lx, ly = (ix + 0.5) * sx * m, (iy + 0.5) * sy * m
                    lamps.append(f'<light name="lamp{len(lamps)}" pos="{lx:.3f} {ly:.3f} '
                                 f'{floor.ceiling_mm * m:.3f}" '
                                 f'dir="0 0 -1" diffuse="0.03 0.03 0.03" specular="'
                                 f'{floor.gloss:.3f} {floor.gloss:.3f} {floor.gloss:.3f}" '
                                 f'castshadow="false" attenuation="1 0 0"/>')
                    self._lamp_xy.append((lx * 1000.0, ly * 1000.0))
        tile_rep = 1000.0 / floor.tile_mm
        shadows = bool(floor.shadows or self.obstacles)
        diffuse = 1.0 - ambient
        xml = f"""<mujoco model="gridbt floor">
  <statistic extent="1" center="{cx:.3f} {cy:.3f} 0"/>
  <visual>
    <global offwidth="1600" offheight="1200"/>
    <quality shadowsize="{1024 if shadows else 0}" offsamples="0"/>
    <headlight active="1" ambient="{ambient:.3f} {ambient:.3f} {ambient:.3f}"
               diffuse="0 0 0" specular="0 0 0"/>
    <map znear="0.02" zfar="60" shadowclip="3" shadowscale="0.8"/>
  </visual>
  <asset>
    <texture name="floor" type="2d" file="floor.png"/>
    <material name="floor" texture="floor" texrepeat="{tile_rep:.5f} {tile_rep:.5f}"
              texuniform="true" specular="{min(1.0, floor.gloss):.3f}" shininess="0.3"/>
    <material name="tape" specular="0.2" shininess="0.5"/>
    {''.join(materials)}
  </asset>
  <worldbody>
    <light name="sky" directional="true" pos="{cx:.3f} {cy:.3f} 3" dir="0.05 0.08 -1"
           diffuse="{diffuse:.3f} {diffuse:.3f} {diffuse:.3f}" specular="0 0 0"
           castshadow="{'true' if shadows else 'false'}"/>
    {''.join(lamps)}
    <geom name="floor" type="plane" pos="{cx:.4f} {cy:.4f} 0" size="{hx:.3f} {hy:.3f} 0.1"
          material="floor"/>
    {''.join(geoms)}
    <camera name="eye" pos="0 0 0.4" fovy="45"/>
  </worldbody>
</mujoco>"""
        return xml, assets

    # ----- the camera ------------------------------------------------------------------
    def _pinhole(self, camera: CameraModel) -> tuple[np.ndarray, np.ndarray, tuple[int, int],
                                                     float]:
        """remap maps (supersampled output pixel -> pinhole render pixel), the render size
        and its vertical field of view (deg), per camera (cached)."""
        key = camera
        if key in self._maps:
            return self._maps[key]
        ss = SUPERSAMPLE
        w, h = camera.width, camera.height
        us = (np.arange(w * ss) + 0.5) / ss - 0.5
        vs = (np.arange(h * ss) + 0.5) / ss - 0.5
        uu, vv = np.meshgrid(us, vs)
        rays = camera.rays(np.column_stack([uu.ravel(), vv.ravel()]))   # robot frame
        R_rc, _ = camera.robot_to_camera
        c = rays @ R_rc.T                                               # camera frame
        x, y = c[:, 0] / c[:, 2], c[:, 1] / c[:, 2]
        K = np.asarray(camera.K, dtype=float)
        f = ss * max(K[0, 0], K[1, 1])
        half_w = float(np.max(np.abs(x))) * f + 2.0
        half_h = float(np.max(np.abs(y))) * f + 2.0
        rw, rh = int(math.ceil(half_w)) * 2, int(math.ceil(half_h)) * 2
        map_x = (x * f + (rw - 1) / 2).reshape(h * ss, w * ss).astype(_F)
        map_y = (y * f + (rh - 1) / 2).reshape(h * ss, w * ss).astype(_F)
        fovy = math.degrees(2 * math.atan(rh / 2 / f))
        self._maps[key] = (map_x, map_y, (rw, rh), fovy)
        return self._maps[key]

    def _renderer(self, size: tuple[int, int]) -> Any:
        r = self._renderers.get(size)
        if r is None:
            try:
                r = self._mj.Renderer(self.model, size[1], size[0], max_geom=MAX_PIECES + 2000)
            except Exception as exc:  # noqa: BLE001 - GL set-up fails in many ways
                raise ConfigError("sim.renderer", f"MuJoCo could not open a headless GL "
                                  f"context ({os.environ.get('MUJOCO_GL')}): {exc}; install "
                                  "libegl1 or libosmesa6") from None
            self._renderers[size] = r
        return r

    def _place_camera(self, camera: CameraModel, pose: Pose, fovy: float) -> None:
        """The MuJoCo camera at the true camera's place for the robot at `pose`."""
        R_rc, _ = camera.robot_to_camera
        a = math.radians(pose.phi_deg)
        Rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0],
                       [0.0, 0.0, 1.0]])
        R_wc = R_rc @ Rz.T                     # rows: the camera's axes in the world
        centre = np.array([pose.x, pose.y, 0.0]) + Rz @ camera.position_mm
        # MuJoCo's camera: x right, y up, looks along −z (OpenCV: y down, looks along +z)
        xmat = np.column_stack([R_wc[0], -R_wc[1], -R_wc[2]])
        quat = np.zeros(4)
        self._mj.mju_mat2Quat(quat, xmat.ravel())
        self.model.cam_pos[self._cam] = centre / 1000.0
        self.model.cam_quat[self._cam] = quat
        self.model.cam_fovy[self._cam] = fovy

    def _scene_at(self, t: float, pose: Pose) -> None:
        """Obstacles present at t, the moving shadows where they are at t, the lamps
        nearest the robot lit."""
        if self._lamp_xy:
            d = np.hypot(*(np.asarray(self._lamp_xy) - (pose.x, pose.y)).T)
            lit = set(np.argsort(d)[:LIT_LAMPS].tolist())
            for i, light in enumerate(self._lamps):
                self.model.light_active[light] = i in lit
        for g, ob, z in zip(self._obstacle_geoms, self.obstacles, self._obstacle_z,
                            strict=True):
            self.model.geom_pos[g][2] = z if ob.active(t) else -50.0
        for i in self._moving:
            sh = self.floor.shadows[i]
            body = self.model.body(f"shade{i}")
            self.data.mocap_pos[body.mocapid[0]][:2] = (
                (sh.center_mm[0] + sh.velocity_mm_s[0] * t) / 1000.0,
                (sh.center_mm[1] + sh.velocity_mm_s[1] * t) / 1000.0)

    def _shot(self, camera: CameraModel, pose: Pose) -> np.ndarray:
        """One pinhole render resampled to the true camera (float32 BGR, supersampled)."""
        map_x, map_y, size, fovy = self._pinhole(camera)
        self._place_camera(camera, pose, fovy)
        self._mj.mj_kinematics(self.model, self.data)
        self._mj.mj_camlight(self.model, self.data)
        r = self._renderer(size)
        r.update_scene(self.data, camera=self._cam)
        rgb = r.render()
        self.rendered += 1
        img = cv2.remap(rgb, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return img[..., ::-1].astype(_F)

    def frame(self, camera: CameraModel, pose: Pose, t: float = 0.0,
              motion: tuple[float, float, float] | None = None, exposure_ms: float = 0.0,
              rolling_shutter_ms: float = 0.0) -> np.ndarray:
        """The noise-free frame (float32 BGR at the camera's resolution)."""
        self._scene_at(t, pose)
        moving = motion is not None and (math.hypot(motion[0], motion[1]) > 1.0
                                         or abs(motion[2]) > 0.5)
        if not moving or (exposure_ms <= 0 and rolling_shutter_ms <= 0):
            img = self._shot(camera, pose)
        else:
            assert motion is not None
            readout, exposure = rolling_shutter_ms / 1000.0, exposure_ms / 1000.0
            rows = (-0.5, 0.0, 0.5) if readout > 0 else (0.0,)
            taps = (-0.25, 0.25) if exposure > 0 else (0.0,)
            bands = [np.mean([self._shot(camera, _moved(pose, motion, r * readout + e * exposure))
                              for e in taps], axis=0) for r in rows]
            img = bands[0] if len(bands) == 1 else _blend_rows(bands)
        size = (camera.width, camera.height)
        return np.asarray(cv2.resize(img, size, interpolation=cv2.INTER_AREA), dtype=_F)

    def render_view(self, camera: CameraModel, pose: Pose, floor: FloorSpec | None = None,
                    tape_segments: Any = None, *, rng: np.random.Generator | None = None,
                    noise_std: float = 0.0, blur_px: float = 0.0, brightness: float = 1.0,
                    glare: Any = None, covered: bool = False, gaps: Any = None,
                    obstacles: Any = None, supersample: int = 1,
                    jpeg_quality: int | None = None, t: float = 0.0,
                    motion: tuple[float, float, float] | None = None,
                    exposure_ms: float = 0.0, rolling_shutter_ms: float = 0.0,
                    gains: tuple[float, float, float] | None = None,
                    image_gradient: tuple[float, float] = (0.0, 0.0),
                    markers: Any = ()) -> np.ndarray:
        """`gridbt.hw.sim.render.render_view` on this scene (floor, tape, gaps, obstacles
        and markers are the scene's, fixed when it was built)."""
        rng = rng if rng is not None else np.random.default_rng(0)
        if covered:
            img = np.full((camera.height, camera.width, 3), 10.0, dtype=_F)
        else:
            img = self.frame(camera, pose, t, motion, exposure_ms, rolling_shutter_ms)
        return finish_frame(img, rng, covered=covered, noise_std=noise_std, blur_px=blur_px,
                            brightness=brightness, glare=glare, jpeg_quality=jpeg_quality,
                            gains=gains, image_gradient=image_gradient)

    def close(self) -> None:
        """Free the GL contexts."""
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()


def _moved(pose: Pose, motion: tuple[float, float, float], dt: float) -> Pose:
    """The pose dt seconds later at a constant robot-frame velocity (dt small)."""
    vx, vy, w = motion
    a = math.radians(pose.phi_deg)
    return Pose(pose.x + dt * (math.cos(a) * vx - math.sin(a) * vy),
                pose.y + dt * (math.sin(a) * vx + math.cos(a) * vy), pose.phi_deg + dt * w)


def _blend_rows(bands: list[np.ndarray]) -> np.ndarray:
    """Rows from renders at the top, middle and bottom rows' instants, linearly between."""
    h = bands[0].shape[0]
    r = np.linspace(0.0, 2.0, h, dtype=_F)[:, None, None]
    lo = np.clip(r, 0.0, 1.0)
    hi = np.clip(r - 1.0, 0.0, 1.0)
    out: np.ndarray = (bands[0] * (1 - lo) + bands[1] * (lo - hi) + bands[2] * hi).astype(_F)
    return out


__all__ = ["INSTALL_HINT", "MujocoFloor", "gl_backend", "load_mujoco"]
