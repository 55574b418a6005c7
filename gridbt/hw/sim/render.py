"""Floor renderer: what the robot's camera sees of a tiled, glossy floor with tape on it.

Vectorised: the per-pixel rays of a camera are computed once (cached on the CameraModel)
as floor points and mirrored ceiling points in the robot frame; each frame only moves
them into the world by the robot pose and colours them. The floor pattern (tiles, grout,
terrazzo speckle) comes from an integer hash of the world position, so it stays fixed in
the world from frame to frame. Tape is anti-aliased along its edge by the pixel footprint.

What the lab adds to that (all vectorised, no per-pixel Python): light that changes
across the floor and soft shadows (`FloorSpec.light_gradient_per_m`, `shadows`), red
things that are not the tape (`red_clutter`), faded tape (`tape_fade`), a rolling
shutter and motion blur for a moving robot (`motion`, `rolling_shutter_ms`,
`exposure_ms`), and per-channel gains and a brightness gradient over the image (white
balance, lens fall-off: `gains`, `image_gradient`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from gridbt.hw.interfaces import Pose
from gridbt.hw.sim.optics import finish_frame
from gridbt.hw.sim.settings import FloorSpec
from gridbt.perception.camera import CameraModel
from gridbt.world.markers import MARGIN_CELLS, PlacedMarker, marker_bitmap, marker_cells

__all__ = ["FloorSpec", "render_view"]

_F = np.float32


_M1, _M2, _M3 = np.uint32(0x9E3779B1), np.uint32(0x85EBCA77), np.uint32(0x2C1B3C6D)


def _hash8(ix: np.ndarray, iy: np.ndarray, seed: int) -> np.ndarray:
    """A well-mixed 8-bit hash (0-255, intp) of integer cells, for table look-ups."""
    h = (ix.astype(np.int32).view(np.uint32) * _M1) ^ (iy.astype(np.int32).view(np.uint32) * _M2)
    h ^= np.uint32(seed & 0xFFFFFFFF)
    h ^= h >> np.uint32(15)
    h *= _M3
    h ^= h >> np.uint32(13)
    h *= _M1
    return (h >> np.uint32(24)).astype(np.intp)


@functools.lru_cache(maxsize=32)
def _base_colour(floor: FloorSpec) -> np.ndarray:
    """The mean floor colour (tile with its chips), the colour luminance 1 maps to."""
    fd, fg = floor.speckle_dark, floor.speckle_grey
    result: np.ndarray = (fd * np.asarray(floor.dark_bgr) + fg * np.asarray(floor.grey_bgr)
                          + (1 - fd - fg) * np.asarray(floor.tile_bgr)).astype(_F)
    return result


@functools.lru_cache(maxsize=32)
def _grout_level(floor: FloorSpec) -> float:
    """Grout luminance relative to the mean floor colour."""
    return float(np.mean(floor.grout_bgr) / np.mean(_base_colour(floor)))


@functools.lru_cache(maxsize=32)
def _chip_table(floor: FloorSpec) -> np.ndarray:
    """256 luminance deviations (from the mean) for the hashed chip cells."""
    mean = float(np.mean(_base_colour(floor)))
    levels = np.linspace(0.5 / 256, 1 - 0.5 / 256, 256)
    lum = np.where(levels < floor.speckle_dark, np.mean(floor.dark_bgr),
                   np.where(levels < floor.speckle_dark + floor.speckle_grey,
                            np.mean(floor.grey_bgr), np.mean(floor.tile_bgr)))
    return (lum / mean - 1.0).astype(_F)


def _fade(area: np.ndarray, speckle_mm: float) -> np.ndarray:
    """Chip contrast left after a pixel averages over its footprint."""
    result: np.ndarray = np.clip(_F(speckle_mm) / np.maximum(area, _F(1e-3)), 0.0, 1.0).astype(_F)
    return result


def _gloss(pose: Pose, vc: _ViewCache, floor: FloorSpec) -> np.ndarray | None:
    """Additive highlight of the ceiling lamps mirrored in the glossy floor (fixed lamps)."""
    if floor.gloss <= 0:
        return None
    QX, QY = _to_world(pose, vc.qx, vc.qy)
    lamp = (_periodic_box(QX, floor.lamp_spacing_mm[0], floor.lamp_size_mm[0],
                          floor.lamp_blur_mm)
            * _periodic_box(QY, floor.lamp_spacing_mm[1], floor.lamp_size_mm[1],
                            floor.lamp_blur_mm))
    result: np.ndarray | None = lamp * vc.fresnel * _F(255.0 * floor.gloss)
    return result


@dataclass
class _ViewCache:
    """Per camera and supersampling: robot-frame samples that every frame reuses."""

    shape: tuple[int, int]
    valid: np.ndarray      # (N,) bool: sample sees the floor within range
    fx: np.ndarray         # (M,) floor points of the valid samples, robot frame
    fy: np.ndarray
    du: np.ndarray         # (M,2) floor step per sample column, robot frame
    dv: np.ndarray         # (M,2) floor step per sample row
    area: np.ndarray       # (M,) footprint size, mm
    reach: np.ndarray      # (M,) upper bound of the footprint in any direction, mm
    qx: np.ndarray         # (M,) mirrored ceiling points (glossy reflections)
    qy: np.ndarray
    fresnel: np.ndarray    # (M,) reflection weight, stronger at grazing angles
    soft_area: np.ndarray  # (M,) edge ramp width for grout lines, mm
    fade: np.ndarray       # (M,) chip contrast for fade_mm chips
    fade_mm: float
    all_valid: bool
    centre: np.ndarray     # bounding circle of the visible floor (robot frame)
    radius: float
    row_frac: np.ndarray   # (M,) sample row from the top, −0.5 (top) .. 0.5 (bottom)


def _view_cache(camera: CameraModel, supersample: int, floor: FloorSpec) -> _ViewCache:
    key = ("render", supersample, floor.ceiling_mm, floor.max_range_mm)
    cache = camera._cache
    if key in cache:
        result: _ViewCache = cache[key]
        return result
    grid = camera.pixel_grid(supersample)
    pts = np.asarray(grid["floor"], dtype=float)
    h, w = pts.shape[:2]
    cam = camera.position_mm
    rng = np.hypot(pts[..., 0] - cam[0], pts[..., 1] - cam[1])
    valid = np.isfinite(pts[..., 0]) & (rng <= floor.max_range_mm)
    with np.errstate(invalid="ignore"):
        dv, du = np.gradient(pts, axis=(0, 1))
    area = np.sqrt(np.abs(du[..., 0] * dv[..., 1] - du[..., 1] * dv[..., 0]))
    rays = np.asarray(grid["rays"], dtype=float)
    dz = np.abs(rays[..., 2])
    with np.errstate(divide="ignore", invalid="ignore"):
        reach = (cam[2] + floor.ceiling_mm) / dz
    q = cam[:2] + rays[..., :2] * reach[..., None]
    fresnel = 0.25 + 0.75 * (1.0 - dz) ** 3
    flat = valid.ravel()
    fill = np.where(np.isfinite(du), du, 0.0), np.where(np.isfinite(dv), dv, 0.0)
    vp = pts.reshape(-1, 2)[flat]
    centre = 0.5 * (vp.min(axis=0) + vp.max(axis=0)) if len(vp) else np.zeros(2)
    radius = float(np.max(np.hypot(*(vp - centre).T))) if len(vp) else 0.0
    vc = _ViewCache(
        shape=(h, w), valid=flat,
        fx=vp[:, 0].astype(_F), fy=vp[:, 1].astype(_F),
        du=fill[0].reshape(-1, 2)[flat].astype(_F), dv=fill[1].reshape(-1, 2)[flat].astype(_F),
        area=np.nan_to_num(area.ravel()[flat], nan=1.0).astype(_F),
        reach=(np.hypot(*fill[0].reshape(-1, 2)[flat].T)
               + np.hypot(*fill[1].reshape(-1, 2)[flat].T)).astype(_F),
        qx=q[..., 0].ravel()[flat].astype(_F), qy=q[..., 1].ravel()[flat].astype(_F),
        fresnel=fresnel.ravel()[flat].astype(_F), centre=centre, radius=radius,
        soft_area=np.zeros(0, _F), fade=np.zeros(0, _F), fade_mm=floor.speckle_mm,
        all_valid=bool(flat.all()),
        row_frac=(np.repeat(np.arange(h) / max(h - 1, 1) - 0.5, w)[flat]).astype(_F),
    )
    vc.soft_area = np.maximum(vc.area, _F(0.5))
    vc.fade = _fade(vc.area, floor.speckle_mm)
    cache[key] = vc
    return vc


def _to_world(pose: Pose, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c, s = math.cos(math.radians(pose.phi_deg)), math.sin(math.radians(pose.phi_deg))
    return (_F(pose.x) + _F(c) * x - _F(s) * y, _F(pose.y) + _F(s) * x + _F(c) * y)


def _soft_inside(d: np.ndarray, half: float,
                 soft: np.ndarray | float | np.floating) -> np.ndarray:
    """Coverage of a band |d| <= half, with a linear ramp `soft` wide at the edge (a hard
    edge when `soft` is 0)."""
    result: np.ndarray = np.clip((half - d) / np.maximum(soft, _F(1e-6)) + _F(0.5), 0.0, 1.0)
    return result


def _periodic_box(q: np.ndarray, period: float, size: float, blur: float) -> np.ndarray:
    """1 inside boxes of `size` repeating every `period` (centred at (k + ½)·period), soft."""
    r = q * _F(1.0 / period)
    m = np.abs(r - np.floor(r) - _F(0.5)) * _F(period)
    return _soft_inside(m, size / 2, _F(blur))


def _in_polygon(x: np.ndarray, y: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon for many points (vectorised over points, loop over edges)."""
    inside = np.zeros(x.shape, dtype=bool)
    n = len(poly)
    for i in range(n):
        x0, y0 = poly[i]
        x1, y1 = poly[(i + 1) % n]
        if y0 == y1:
            continue
        crosses = (y0 > y) != (y1 > y)
        xc = x0 + (y - y0) * ((x1 - x0) / (y1 - y0))
        inside ^= crosses & (x < xc)
    return inside


def _segment_distance(x: np.ndarray, y: np.ndarray, segs: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance to the nearest segment and the offset vector (point − nearest point)."""
    best = np.full(x.shape, np.inf, dtype=_F)
    ex_best = np.zeros(x.shape, dtype=_F)
    ey_best = np.zeros(x.shape, dtype=_F)
    for (ax, ay), (bx, by) in segs:
        dx, dy = bx - ax, by - ay
        l2 = dx * dx + dy * dy
        px, py = x - _F(ax), y - _F(ay)
        if l2 > 0:
            t = np.clip((px * _F(dx) + py * _F(dy)) * _F(1.0 / l2), 0.0, 1.0)
            ex, ey = px - t * _F(dx), py - t * _F(dy)
        else:
            ex, ey = px, py
        d2 = ex * ex + ey * ey
        better = d2 < best
        np.copyto(best, d2, where=better)
        np.copyto(ex_best, ex, where=better)
        np.copyto(ey_best, ey, where=better)
    return np.sqrt(best), ex_best, ey_best


def render_view(
    camera: CameraModel,
    pose: Pose,
    floor: FloorSpec | None = None,
    tape_segments: np.ndarray | Sequence | None = None,
    *,
    rng: np.random.Generator | None = None,
    noise_std: float = 0.0,
    blur_px: float = 0.0,
    brightness: float = 1.0,
    glare: int | Sequence[tuple[float, float, float, float]] | None = None,
    covered: bool = False,
    gaps: Sequence[np.ndarray | Sequence] | None = None,
    obstacles: Sequence[tuple[float, float, float]] | None = None,
    supersample: int = 1,
    jpeg_quality: int | None = None,
    t: float = 0.0,
    motion: tuple[float, float, float] | None = None,
    exposure_ms: float = 0.0,
    rolling_shutter_ms: float = 0.0,
    gains: tuple[float, float, float] | None = None,
    image_gradient: tuple[float, float] = (0.0, 0.0),
    markers: Sequence[PlacedMarker] = (),
) -> np.ndarray:
    """Render the camera's view (HxWx3 uint8 BGR) with the robot at `pose` (world mm, deg).

    tape_segments: (K,2,2) world mm endpoints of tape centre lines. glare: a number of
    random spots, or spots (u, v, radius_px, strength 0-1) in output pixels. gaps: world
    regions without tape, each a polygon (M>=3 points) or a segment (2 points; tape within
    one tape width of it is missing). obstacles: flat footprints (x, y, radius) world mm.
    covered: the lens is covered (dark frame). rng drives noise and random glare
    (default_rng(0) when None, so frames are reproducible). jpeg_quality: pass the frame
    through JPEG like the real camera. t: the clock time (moving shadows). motion: the
    robot's velocity at the capture (vx, vy mm/s, ω deg/s, robot frame): with
    `rolling_shutter_ms` each row sees the floor from where the robot was when that row
    was exposed (the middle row at `pose`), with `exposure_ms` the image is smeared along
    the floor's motion in the image. gains: B, G, R multipliers (white balance);
    image_gradient: brightness right minus left edge and bottom minus top, fraction.
    markers: node markers on the floor (matte paper, printed codes).
    """
    floor = floor or FloorSpec()
    rng = rng if rng is not None else np.random.default_rng(0)
    w_out, h_out = camera.width, camera.height
    if covered:
        img = np.full((h_out, w_out, 3), 10.0, dtype=_F)
    else:
        ss = max(1, int(supersample))
        shutter = (motion, rolling_shutter_ms / 1000.0) if motion is not None else None
        img = _render_floor(camera, pose, floor, tape_segments, gaps, obstacles, ss, t,
                            shutter, markers)
        if motion is not None and exposure_ms > 0:
            img = _motion_blur(img, camera, floor, ss, motion, exposure_ms / 1000.0)
    return finish_frame(img, rng, covered=covered, noise_std=noise_std, blur_px=blur_px,
                        brightness=brightness, glare=glare, jpeg_quality=jpeg_quality,
                        gains=gains, image_gradient=image_gradient)


def _render_floor(camera: CameraModel, pose: Pose, floor: FloorSpec,
                  tape_segments: np.ndarray | Sequence | None,
                  gaps: Sequence | None, obstacles: Sequence | None, ss: int,
                  time_s: float = 0.0,
                  shutter: tuple[tuple[float, float, float], float] | None = None,
                  markers: Sequence[PlacedMarker] = ()) -> np.ndarray:
    """The noise-free floor image (float32 BGR) at output resolution."""
    vc = _view_cache(camera, ss, floor)
    h, w = vc.shape
    if shutter is not None and shutter[1] > 0:
        X, Y = _to_world_rolling(pose, vc, shutter[0], shutter[1])
    else:
        X, Y = _to_world(pose, vc.fx, vc.fy)

    # tiles: luminance from per-tile tone, terrazzo chips (faded out where a pixel covers
    # many chips) and grout lines; one colour multiply at the end
    t = _F(1.0 / floor.tile_mm)
    ax, ay = X * t, Y * t
    tone = _F(1.0) + _F(floor.tile_tone / 256.0) * (
        _hash8(np.floor(ax), np.floor(ay), floor.seed ^ 0x5A5A).astype(_F) - _F(128.0))
    cell = _F(1.0 / floor.speckle_mm)
    table = _chip_table(floor)
    chip = table[_hash8(np.floor(X * cell), np.floor(Y * cell), floor.seed)]
    fade = vc.fade if vc.fade_mm == floor.speckle_mm else _fade(vc.area, floor.speckle_mm)
    lum = (_F(1.0) + chip * fade) * tone
    gx = np.abs(ax - np.rint(ax))
    gy = np.abs(ay - np.rint(ay))
    g = _soft_inside(np.minimum(gx, gy) * _F(floor.tile_mm), floor.grout_mm / 2, vc.soft_area)
    lum += (_F(_grout_level(floor)) - lum) * g
    gloss = _gloss(pose, vc, floor)
    base = _base_colour(floor)
    planes = [lum * base[k] for k in range(3)]          # B, G, R

    # tape: coverage from the distance to the nearest centre line, edge ramp = footprint
    segs = _visible_segments(tape_segments, pose, vc, floor.tape_width_mm)
    if len(segs):
        # cheap pass: distance to each segment's infinite line picks the candidates; the
        # exact distance to the segments is then only computed for those
        reach = _F(floor.tape_width_mm / 2) + _F(0.5) * vc.reach
        cand = np.zeros(X.shape, np.bool_)
        for (ax, ay), (bx, by) in segs:
            length = math.hypot(bx - ax, by - ay)
            if length == 0:
                continue
            nx, ny = -(by - ay) / length, (bx - ax) / length
            cand |= np.abs(X * _F(nx) + Y * _F(ny) - _F(nx * ax + ny * ay)) < reach
        idx = np.flatnonzero(cand)
        if len(idx):
            dist, ex, ey = _segment_distance(X[idx], Y[idx], segs)
            keep = dist < reach[idx]
            idx, dist, ex, ey = idx[keep], dist[keep], ex[keep], ey[keep]
        if len(idx):
            alpha = _tape_alpha(pose, vc, idx, dist, ex, ey, floor)
            if floor.tape_fade > 0:
                alpha *= _F(1.0) - _tape_fade(X[idx], Y[idx], floor)
            for gap in gaps or ():
                gp = np.asarray(gap, dtype=float).reshape(-1, 2)
                if len(gp) == 2:
                    gd, _, _ = _segment_distance(X[idx], Y[idx], gp[None])
                    alpha[gd <= floor.tape_width_mm] = 0.0
                elif len(gp) >= 3:
                    alpha[_in_polygon(X[idx], Y[idx], gp)] = 0.0
            for k, plane in enumerate(planes):
                sub = plane[idx]
                plane[idx] = sub + (_F(floor.tape_bgr[k]) - sub) * alpha

    if floor.red_clutter:
        _clutter(planes, X, Y, lum, pose, vc, floor)
    if markers:
        _markers(planes, X, Y, pose, vc, markers)
    for ox, oy, orad in obstacles or ():
        inside = (X - _F(ox)) ** 2 + (Y - _F(oy)) ** 2 <= _F(orad) ** 2
        for k, plane in enumerate(planes):
            plane[inside] = _F(floor.obstacle_bgr[k])
    light = _light(X, Y, pose, vc, floor, time_s)
    if light is not None:
        for plane in planes:
            plane *= light
    if gloss is not None:
        for plane in planes:
            plane += gloss

    if vc.all_valid:
        img = cv2.merge([p.reshape(h, w) for p in planes])
    else:
        full = np.empty((3, h * w), dtype=_F)
        for k in range(3):
            full[k] = _F(floor.wall_bgr[k])
            full[k][vc.valid] = planes[k]
        img = cv2.merge([p.reshape(h, w) for p in full])
    if ss > 1:
        img = cv2.resize(img, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
    result: np.ndarray = img
    return result


def _visible_segments(tape_segments: np.ndarray | Sequence | None, pose: Pose,
                      vc: _ViewCache, width: float) -> np.ndarray:
    """Segments that come within reach of the visible floor (bounding-circle cull)."""
    if tape_segments is None:
        return np.zeros((0, 2, 2))
    segs = np.asarray(tape_segments, dtype=float).reshape(-1, 2, 2)
    if not len(segs):
        return segs
    cx, cy = _to_world(pose, np.array([vc.centre[0]]), np.array([vc.centre[1]]))
    c = np.array([float(cx[0]), float(cy[0])])
    a, b = segs[:, 0], segs[:, 1]
    d = b - a
    l2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    t = np.clip(np.einsum("ij,ij->i", c - a, d) / l2, 0.0, 1.0)
    dist = np.hypot(*(a + t[:, None] * d - c).T)
    result: np.ndarray = segs[dist <= vc.radius + width]
    return result


def _tape_alpha(pose: Pose, vc: _ViewCache, idx: np.ndarray, dist: np.ndarray,
                ex: np.ndarray, ey: np.ndarray, floor: FloorSpec) -> np.ndarray:
    """Tape coverage of samples `idx`, ramped over the footprint across the tape edge."""
    inv = _F(1.0) / np.maximum(dist, _F(1e-6))
    nx, ny = ex * inv, ey * inv                  # world normal away from the centre line
    c, s = math.cos(math.radians(pose.phi_deg)), math.sin(math.radians(pose.phi_deg))
    rnx, rny = _F(c) * nx + _F(s) * ny, _F(-s) * nx + _F(c) * ny   # to robot frame
    du, dv = vc.du[idx], vc.dv[idx]
    across = np.sqrt((rnx * du[:, 0] + rny * du[:, 1]) ** 2
                     + (rnx * dv[:, 0] + rny * dv[:, 1]) ** 2)
    soft = np.maximum(across, _F(floor.tape_edge_mm))
    return _soft_inside(dist, floor.tape_width_mm / 2, soft)


# ----- what the lab adds ---------------------------------------------------------------------
def _to_world_rolling(pose: Pose, vc: _ViewCache, motion: tuple[float, float, float],
                      readout_s: float) -> tuple[np.ndarray, np.ndarray]:
    """World points of the samples, each row seen from the pose at its own exposure time."""
    dt = vc.row_frac * _F(readout_s)
    vx, vy, w = motion
    a0 = math.radians(pose.phi_deg)
    c0, s0 = math.cos(a0), math.sin(a0)
    px = _F(pose.x) + dt * _F(c0 * vx - s0 * vy)
    py = _F(pose.y) + dt * _F(s0 * vx + c0 * vy)
    phi = _F(a0) + dt * _F(math.radians(w))
    c, s = np.cos(phi), np.sin(phi)
    return px + c * vc.fx - s * vc.fy, py + s * vc.fx + c * vc.fy


def _tape_fade(x: np.ndarray, y: np.ndarray, floor: FloorSpec) -> np.ndarray:
    """Fraction of the tape's colour lost at world points: patches of 30 mm, ½–1½ × fade."""
    cell = _F(1.0 / 30.0)
    hsh = _hash8(np.floor(x * cell), np.floor(y * cell), floor.seed ^ 0x7A9E).astype(_F)
    return np.clip(_F(floor.tape_fade) * (_F(0.5) + hsh * _F(1.0 / 255.0)), 0.0, 1.0)


def _in_view(pose: Pose, vc: _ViewCache, x: float, y: float, radius: float) -> bool:
    """Can a circle (world mm) overlap the visible floor?"""
    cx, cy = _to_world(pose, np.array([vc.centre[0]]), np.array([vc.centre[1]]))
    return math.hypot(float(cx[0]) - x, float(cy[0]) - y) <= vc.radius + radius


def _light(X: np.ndarray, Y: np.ndarray, pose: Pose, vc: _ViewCache, floor: FloorSpec,
           t: float) -> np.ndarray | None:
    """Illumination of the floor samples (1 = nominal), or None when it is uniform."""
    gx, gy = floor.light_gradient_per_m
    light = None
    if gx or gy:
        light = np.clip(_F(1.0) + X * _F(gx / 1000.0) + Y * _F(gy / 1000.0), 0.2, 3.0)
    for sh in floor.shadows:
        cx = sh.center_mm[0] + sh.velocity_mm_s[0] * t
        cy = sh.center_mm[1] + sh.velocity_mm_s[1] * t
        if sh.depth <= 0 or not _in_view(pose, vc, cx, cy, sh.radius_mm + sh.softness_mm):
            continue
        d = np.hypot(X - _F(cx), Y - _F(cy))
        if sh.softness_mm > 0:
            f = np.clip((d - _F(sh.radius_mm)) * _F(1.0 / sh.softness_mm), 0.0, 1.0)
            f = f * f * (_F(3.0) - _F(2.0) * f)
        else:
            f = (d > _F(sh.radius_mm)).astype(_F)
        dark = _F(1.0) - _F(sh.depth) * (_F(1.0) - f)
        light = dark if light is None else light * dark
    return light


def _clutter(planes: list[np.ndarray], X: np.ndarray, Y: np.ndarray, lum: np.ndarray,
             pose: Pose, vc: _ViewCache, floor: FloorSpec) -> None:
    """Paint the red clutter onto the floor planes (in place), edges ramped by footprint."""
    soft = vc.soft_area
    for item in floor.red_clutter:
        col = item.colour
        if item.kind == "cable":
            pts = np.asarray(item.points_mm, dtype=float)
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            mid = 0.5 * (lo + hi)
            if not _in_view(pose, vc, float(mid[0]), float(mid[1]),
                            float(np.hypot(*(hi - lo))) / 2 + item.width_mm):
                continue
            segs = np.stack([pts[:-1], pts[1:]], axis=1)
            dist, _, _ = _segment_distance(X, Y, segs)
            alpha = _soft_inside(dist, item.width_mm / 2, soft)
            tone = np.ones_like(lum)
        else:
            assert item.at_mm is not None
            if item.kind == "tile":
                tile = floor.tile_mm
                cx = (math.floor(item.at_mm[0] / tile) + 0.5) * tile
                cy = (math.floor(item.at_mm[1] / tile) + 0.5) * tile
                length = width = tile - floor.grout_mm
                angle = 0.0
                tone = lum    # the tile keeps the floor's chips and tone
            else:
                cx, cy = item.at_mm
                length, width = item.size_mm
                angle = math.radians(item.angle_deg)
                tone = np.ones_like(lum)
            if not _in_view(pose, vc, cx, cy, math.hypot(length, width) / 2):
                continue
            c, s = math.cos(angle), math.sin(angle)
            dx, dy = X - _F(cx), Y - _F(cy)
            u = np.abs(dx * _F(c) + dy * _F(s))
            v = np.abs(dy * _F(c) - dx * _F(s))
            alpha = _soft_inside(u, length / 2, soft) * _soft_inside(v, width / 2, soft)
        hit = np.flatnonzero(alpha > 0)
        if not len(hit):
            continue
        a = alpha[hit]
        for k, plane in enumerate(planes):
            sub = plane[hit]
            plane[hit] = sub + (_F(col[k]) * tone[hit] - sub) * a


#: printed paper and toner, BGR
PAPER_BGR, INK_BGR = (228.0, 230.0, 232.0), (28.0, 28.0, 30.0)
_PX_PER_CELL = 8


def _markers(planes: list[np.ndarray], X: np.ndarray, Y: np.ndarray, pose: Pose,
             vc: _ViewCache, markers: Sequence[PlacedMarker]) -> None:
    """Paint the printed markers (paper with its white margin) onto the floor planes, in
    place: the samples' world points are turned into the code's bitmap and looked up with
    cv2.remap (bilinear: the code's edges ramp over about a tenth of a cell)."""
    for m in markers:
        cells = marker_cells(m.dictionary)
        across = cells + 2 * MARGIN_CELLS
        pitch = m.side_mm / cells
        if not _in_view(pose, vc, m.centre_mm[0], m.centre_mm[1], across * pitch * 0.75):
            continue
        a = math.radians(m.angle_deg)
        c, s = _F(math.cos(a)), _F(math.sin(a))
        dx, dy = X - _F(m.centre_mm[0]), Y - _F(m.centre_mm[1])
        half = _F(across * pitch / 2)
        xl, yl = dx * c + dy * s, dy * c - dx * s
        hit = np.flatnonzero((np.abs(xl) < half) & (np.abs(yl) < half))
        if not len(hit):
            continue
        k = _F(_PX_PER_CELL / pitch)
        n = len(hit)
        rows = -(-n // 1024)                 # remap's maps: at most 32767 wide, so 1024
        col = np.zeros(rows * 1024, _F)
        row = np.zeros(rows * 1024, _F)
        col[:n] = (xl[hit] + half) * k - _F(0.5)
        row[:n] = (half - yl[hit]) * k - _F(0.5)
        bmp = marker_bitmap(m.dictionary, m.id, _PX_PER_CELL)
        white = cv2.remap(bmp, col.reshape(rows, 1024), row.reshape(rows, 1024),
                          cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).ravel()[:n]
        for i, plane in enumerate(planes):
            plane[hit] = _F(INK_BGR[i]) + (_F(PAPER_BGR[i] - INK_BGR[i])) * white


@functools.lru_cache(maxsize=8)
def _pixel_maps(w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel-centre coordinates (for cv2.remap)."""
    xs, ys = np.meshgrid(np.arange(w, dtype=_F), np.arange(h, dtype=_F))
    return xs, ys


def _motion_blur(img: np.ndarray, camera: CameraModel, floor: FloorSpec, ss: int,
                 motion: tuple[float, float, float], exposure_s: float) -> np.ndarray:
    """Smear the image along the floor's motion in it during the exposure.

    A world-fixed floor point P moves in the robot frame by T·(−v − ω × P) over the exposure
    T; the pixel Jacobian (the floor step per pixel column and row) turns that into a
    per-pixel flow, and the image is averaged over taps along it (cv2.remap).
    """
    vc = _view_cache(camera, ss, floor)
    vx, vy, w = motion
    om = math.radians(w)
    T = _F(exposure_s)
    dx = T * (_F(-vx) + _F(om) * vc.fy)
    dy = T * (_F(-vy) - _F(om) * vc.fx)
    du, dv = vc.du, vc.dv
    det = du[:, 0] * dv[:, 1] - dv[:, 0] * du[:, 1]
    det = np.where(np.abs(det) < 1e-9, _F(np.inf), det)
    fc = (dv[:, 1] * dx - dv[:, 0] * dy) / det     # flow in sample columns
    fr = (du[:, 0] * dy - du[:, 1] * dx) / det     # and rows
    h, wd = vc.shape
    flow = np.zeros((2, h * wd), dtype=_F)
    flow[0][vc.valid] = fc
    flow[1][vc.valid] = fr
    fx, fy = flow[0].reshape(h, wd), flow[1].reshape(h, wd)
    if ss > 1:
        size = (camera.width, camera.height)
        fx = cv2.resize(fx, size, interpolation=cv2.INTER_AREA) / _F(ss)
        fy = cv2.resize(fy, size, interpolation=cv2.INTER_AREA) / _F(ss)
    np.clip(fx, -40.0, 40.0, out=fx)
    np.clip(fy, -40.0, 40.0, out=fy)
    longest = float(np.max(np.hypot(fx, fy)))
    if longest < 0.3:
        return img
    taps = int(min(6, max(2, math.ceil(longest) + 1)))
    xs, ys = _pixel_maps(camera.width, camera.height)
    acc = np.zeros_like(img)
    for f in ((np.arange(taps, dtype=_F) + _F(0.5)) / _F(taps) - _F(0.5)):  # sub-interval centres
        acc += cv2.remap(img, xs + f * fx, ys + f * fy, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
    result: np.ndarray = acc * _F(1.0 / taps)
    return result
