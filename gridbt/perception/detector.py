"""Tape detection: BGR frame -> LineObservation (line points, heading, offset, crossing).

Pipeline (the original program's, improved): Cr layer of YCrCb (the tape is red) ->
threshold (fixed, or `auto` = Otsu with a floor) -> opening with a vertical structuring
element (keeps the followed tape, removes tape running across the image) -> the crossing
is what the opening removed -> in a band of rows around each look-ahead row pick the run
nearest the previous estimate (not the first from the left, which jumps to the wrong tape
at crossings), edges refined to sub-pixel on the Cr profile. With a CameraModel the
points go to the floor (robot frame, x forward, y left, mm) and give the tape's heading
and lateral offset. numpy/OpenCV only; no per-pixel Python loops.
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from gridbt.errors import InputError
from gridbt.perception.camera import CameraModel
from gridbt.perception.observation import REF_H, REF_W, LineObservation, VisionConfig, row_centre

__all__ = ["LineObservation", "VisionConfig", "check_image", "detect_line", "masks"]

#: Rows, widths and kernel sizes in VisionConfig are given for this resolution and scaled.


def check_image(image: Any) -> np.ndarray:
    """The image as HxWx3 uint8, or InputError saying what is wrong with it."""
    if not isinstance(image, np.ndarray):
        raise InputError(f"expected an image array, got {type(image).__name__}")
    if image.ndim != 3 or image.shape[2] != 3:
        channels = 1 if image.ndim == 2 else (image.shape[2] if image.ndim == 3 else "?")
        raise InputError(f"expected a colour image with 3 channels (BGR), got shape "
                         f"{list(image.shape)} ({channels} channel(s))")
    if image.dtype != np.uint8:
        raise InputError(f"expected 8-bit pixels, got {image.dtype}")
    h, w = image.shape[:2]
    if h < 16 or w < 16:
        raise InputError(f"image too small for tape detection: {w}x{h} (at least 16x16)")
    return image


@dataclass(frozen=True)
class _Band:
    """One look-ahead band of rows [lo, hi), its mean row and the row it is named by."""

    lo: int
    hi: int
    v: float
    name: int


@dataclass(frozen=True)
class _Plan:
    """Per image size and config: the bands to scan and the kernel sizes."""

    bands: tuple[_Band, ...]
    kernel: np.ndarray
    kernel_near: np.ndarray  # taller, for the rows from `near` down (a near crossing)
    near: int              # (h when the taller opening is not needed)
    min_run: float
    min_cross_w: int
    cross_f: int           # reduction factor for the crossing search
    margin: np.ndarray     # horizontal kernel: the kept tape's neighbourhood
    max_run: float         # a run wider than this is not tape alone
    near_top: int          # the taller opening works on the rows from here down ...
    reach: int             # ... the shorter one on the rows above this (h: on all rows)


_PLANS: dict[tuple[int, int, VisionConfig], _Plan] = {}
_DEFAULT = VisionConfig()


def _plan(w: int, h: int, cfg: VisionConfig) -> _Plan:
    key = (w, h, cfg)
    plan = _PLANS.get(key)
    if plan is None:
        sy = h / REF_H
        half = int(round(cfg.row_band * sy))
        bands = []
        for r in cfg.rows:
            centre = row_centre(r, h)
            lo, hi = max(0, centre - half), min(h, centre + half + 1)
            if lo >= hi:
                raise InputError(f"vision row {r:g} is outside a {w}x{h} image")
            bands.append(_Band(lo, hi, 0.5 * (lo + hi - 1), centre))
        k = max(1, int(round(cfg.open_height * sy)))
        k_near = max(1, int(round(cfg.open_height_near * sy)))
        near = min(h, max(0, int(round(cfg.near_from_row * sy))))
        if near < h and k_near != k:
            # an opened row depends on the mask rows down to 2 (k - 1 - k // 2) below it
            # (erosion, then dilation, both with the kernel's anchor at k // 2): the rows
            # above `near` are opened whole from the rows above `reach`
            near_top, reach = max(0, near - k_near), min(h, near + 2 * (k - 1 - k // 2))
        else:
            near, near_top, reach = h, h, h
        plan = _Plan(tuple(bands), np.ones((k, 1), np.uint8), np.ones((k_near, 1), np.uint8),
                     near, cfg.min_run_px * w / REF_W,
                     max(2, int(round(cfg.crossing_min_width * w))), max(1, w // REF_W),
                     np.ones((1, 4 * max(1, w // REF_W) + 1), np.uint8),
                     cfg.max_run_px * w / REF_W, near_top, reach)
        if len(_PLANS) > 64:
            _PLANS.clear()
        _PLANS[key] = plan
    return plan


def detect_line(image: np.ndarray, camera: CameraModel | None = None,
                config: VisionConfig | None = None, *,
                prev_u: float | tuple[float, float] | None = None,
                stamp: float | None = None) -> LineObservation:
    """Find the followed tape (and a crossing tape) in a BGR frame of any resolution.

    `prev_u`: the previous line centres (far, near) in pixels, or one column for both;
    each row picks the run nearest to it (default: `config.start_u` of the width).
    `stamp` is copied into the observation (pass `frame.stamp`).
    """
    cfg = config or _DEFAULT
    img = check_image(image)
    h, w = img.shape[:2]
    img, level = _normalise_exposure(img, cfg)
    if BLACK_LEVEL <= level < cfg.min_level:
        return LineObservation((), None, None, None, False, None, 0.0, True,
                               f"too dark (floor level {level:.0f} of 255, at least "
                               f"{cfg.min_level:g})", stamp=stamp, level=level)
    plan = _plan(w, h, cfg)
    ycc, cr, mask, opened, thr = _binarise(img, cfg, plan)
    cam = camera.scaled_to((w, h)) if camera is not None else None
    if prev_u is None:
        prev = (cfg.start_u * (w - 1),) * 2
    elif isinstance(prev_u, int | float):
        prev = (float(prev_u),) * 2
    else:
        prev = (float(prev_u[0]), float(prev_u[1]))
    crossing = _crossing(mask, opened, cam, plan)
    blocks = crossing[3] if crossing is not None else [None] * len(plan.bands)
    found = [_scan_band(opened, block, cr, thr, plan, band, p)
             for band, p, block in zip(plan.bands, prev, blocks, strict=False)]
    obs = _observe(found, crossing, cam, cfg, plan, thr, stamp, ycc)
    return dataclasses.replace(obs, level=level)


#: a frame darker than this is black, not dim (a covered lens, a camera with no image):
#: no floor to see at all, the tape is simply not found (`too dark` is for a dim floor)
BLACK_LEVEL = 14.0


def floor_level(img: np.ndarray) -> float:
    """The floor's level: the median luma (0-255) of a frame (every 4th pixel; the floor
    fills most of a frame, the tape a few %)."""
    y = cv2.cvtColor(np.ascontiguousarray(img[::4, ::4]), cv2.COLOR_BGR2GRAY)
    return float(np.median(y))


def _normalise_exposure(img: np.ndarray, cfg: VisionConfig) -> tuple[np.ndarray, float]:
    """The frame brightened so that its floor is at `exposure_level` (never darkened), and
    the floor's level as seen: in a dim room the tape's Cr falls toward the floor's (128 +
    0.71·(R − Y) shrinks with the light), below the threshold's floor at ~0.4×; scaled, the
    colour comes back (the noise with it, which the opening and the edges bear)."""
    level = floor_level(img)
    if cfg.exposure_level <= 0 or level >= cfg.exposure_level or level < cfg.min_level:
        return img, level
    return cv2.convertScaleAbs(img, alpha=cfg.exposure_level / max(level, 1.0)), level


def _binarise(img: np.ndarray, cfg: VisionConfig, plan: _Plan
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """YCrCb, its Cr layer, the tape mask (Cr >= threshold), the opened mask, the threshold."""
    ycc = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)
    cr = cv2.extractChannel(ycc, 1)
    otsu: tuple[float, np.ndarray] | None = None
    if cfg.threshold == "auto":
        otsu = cv2.threshold(cr, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
        thr = max(otsu[0] + 1.0, cfg.auto_min)
    else:
        thr = float(cfg.threshold)
    # Cr >= thr  <=>  Cr > ceil(thr) - 1 on integers: Otsu's own mask (Cr > its threshold)
    # when its threshold is the one used
    level = math.ceil(thr) - 1
    if otsu is not None and otsu[0] == level:
        mask = otsu[1]
    else:
        _, mask = cv2.threshold(cr, level, 255, cv2.THRESH_BINARY)
    if plan.near >= mask.shape[0]:
        opened = cv2.morphologyEx(mask, cv2.MORPH_OPEN, plan.kernel)
    else:
        # below `near` a crossing tape is thicker: open with the taller kernel there (on a
        # few rows more, so that the kernel sees them whole), with the shorter one above
        # (its rows down to `reach` give the rows above `near` as from the whole mask)
        opened = np.empty_like(mask)
        if plan.near > 0:
            cv2.morphologyEx(mask[:plan.reach], cv2.MORPH_OPEN, plan.kernel,
                             dst=opened[:plan.reach])
        tall = cv2.morphologyEx(mask[plan.near_top:], cv2.MORPH_OPEN, plan.kernel_near)
        opened[plan.near:] = tall[plan.near - plan.near_top:]
    return ycc, cr, mask, opened, thr


def _scan_band(opened: np.ndarray, block: np.ndarray | None, cr: np.ndarray, thr: float,
               plan: _Plan, band: _Band, prev: float) -> tuple[float, ...] | None:
    """The tape in one band: (u, v, width, contrast, coverage, left, right, start, end), or
    None. `start`/`end` is the integer run, [start, end) columns.

    The band's rows are summed into one Cr profile (a straight tape stays centred on the
    band's middle row); runs are where that profile reaches the threshold outside the
    crossing's arms, and count when the opened mask supports them (tall enough to be the
    followed tape, not noise); the run nearest `prev` wins and its edges are refined to
    sub-pixel where the profile crosses half-way between the floor and the tape plateau.
    """
    lo, hi = band.lo, band.hi
    n = hi - lo
    prof = cr[lo:hi].sum(axis=0, dtype=np.float32)
    thr_n = thr_c = thr * n
    above = prof >= thr_n
    if block is not None:
        above &= block == 0
    idx = above.nonzero()[0].tolist()
    if not idx:
        return None
    # the runs of consecutive columns, the narrow ones dropped, the nearest `prev` first
    min_run = plan.min_run
    runs = []
    start = prev_i = idx[0]
    for i in idx[1:]:
        if i != prev_i + 1:
            if prev_i + 1 - start >= min_run:
                runs.append((start, prev_i + 1))
            start = i
        prev_i = i
    if prev_i + 1 - start >= min_run:
        runs.append((start, prev_i + 1))
    if len(runs) > 1:
        runs.sort(key=lambda r: abs(0.5 * (r[0] + r[1] - 1) - prev))
    sub = opened[lo:hi]
    for s0, e0 in runs:
        hit_rows = np.count_nonzero(sub[:, s0:e0].any(axis=1))   # the band's rows with it
        if hit_rows:
            break
    else:
        return None
    if e0 - s0 > plan.max_run:
        # far wider than tape: the tape beside something less red (a terracotta tile, a
        # mat) under one threshold; the tape is where the run is reddest, above half-way
        # between the threshold and the run's peak
        seg = prof[s0:e0]
        level_in = 0.5 * (float(seg.max()) + thr_n)
        inner = np.flatnonzero(seg >= level_in)
        if len(inner):
            cuts = np.flatnonzero(np.diff(inner) > 1)
            parts = np.split(inner, cuts + 1)
            parts = [q for q in parts if len(q) >= plan.min_run] or parts
            best = min(parts, key=lambda q: abs(s0 + 0.5 * (q[0] + q[-1]) - prev))
            s0, e0 = s0 + int(best[0]), s0 + int(best[-1]) + 1
            thr_n = level_in
            hit_rows = np.count_nonzero(sub[:, s0:e0].any(axis=1))
    w = prof.shape[0]
    a0, a1 = max(0, s0 - 4), min(w, e0 + 4)
    row = prof[a0:a1].tolist()
    blk = block[a0:a1].tolist() if block is not None else None
    i0, i1 = s0 - a0, e0 - a0
    inner = row[i0 + 1:i1 - 1] if i1 - i0 > 2 else row[i0:i1]
    plateau = sum(inner) / len(inner)
    outside = row[max(0, i0 - 3):max(0, i0 - 1)] + row[i1 + 1:i1 + 3]
    floor = min(sum(outside) / len(outside), thr_n) if outside else thr_n
    level = 0.5 * (plateau + floor)
    left = _edge(row, blk, i0, -1, level, thr_n) + a0
    right = _edge(row, blk, i1 - 1, +1, level, thr_n) + a0
    coverage = float(hit_rows) / n
    return (0.5 * (left + right), band.v, right - left, (plateau - thr_c) / n, coverage,
            left, right, s0, e0)


def _edge(prof: list[float], block: list[int] | None, i: int, step: int, level: float,
          thr: float) -> float:
    """Sub-pixel position where `prof` falls below `level`, walking from pixel i by `step`.

    Stops at the pixel boundary where a crossing arm joins the followed tape (`block`:
    the arm's columns, None without an arm in the band).
    """
    n = len(prof)
    for _ in range(3):
        j = i + step
        if j < 0 or j >= n:
            return i + 0.5 * step
        a, c = prof[i], prof[j]
        if c < level:
            f = (a - level) / (a - c) if a > c else 0.5
            return i + step * min(max(f, 0.0), 1.0)
        if c >= thr and block is not None and block[j]:
            return i + 0.5 * step
        i = j
    return i + 0.5 * step


_GROW_BACK = np.ones((1, 5), np.uint8)     # a crossing's columns in a band, 2 more each side


def _crossing(mask: np.ndarray, opened: np.ndarray, cam: CameraModel | None,
              plan: _Plan) -> tuple[float, float, np.ndarray | None,
                                    list[np.ndarray | None]] | None:
    """The crossing tape: what the opening removed, if a blob of it spans the image.

    Works at most 160 pixels wide (large frames are reduced first: the blob is big).
    Returns (u, v, floor points of its pixels or None, per band the columns it covers, or
    None where it covers none).
    """
    # what the opening removed, less a margin beside the kept tape: that drops the thin
    # slivers the opening trims off a slanted tape's jagged edges (a crossing is wide)
    f = plan.cross_f
    removed = cv2.subtract(mask, cv2.dilate(opened, plan.margin))
    if cv2.countNonZero(removed) < plan.min_cross_w:
        return None
    h, w = removed.shape
    if f == 1:
        keep = removed
    else:
        # a reduced pixel counts when half of its block was removed: a crossing fills its
        # blocks, scattered specks do not
        small = cv2.resize(removed, (w // f, h // f), interpolation=cv2.INTER_AREA)
        keep = cv2.threshold(small, 127, 255, cv2.THRESH_BINARY)[1]
    hs, ws = keep.shape
    # labelling only the box around what was removed is cheaper (the labels keep their
    # order: they are numbered in raster order, which the box does not change)
    bx, by, bw, bh = cv2.boundingRect(keep)
    if bw == 0:
        return None
    # 16-bit labels when the box cannot hold 65535 blobs (8-connected blobs are 2 pixels
    # apart at least): OpenCV gathers their figures 2-3 times faster than with 32 bits
    ltype = cv2.CV_16U if ((bw + 1) // 2) * ((bh + 1) // 2) < 65535 else cv2.CV_32S
    n, labels, stats, cents = cv2.connectedComponentsWithStats(
        keep[by:by + bh, bx:bx + bw], connectivity=8, ltype=ltype)
    # the blobs' figures as plain numbers (a handful of blobs: numpy calls cost more)
    st = stats.tolist()
    left_, top_, width_, height_, area_ = (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP,
                                           cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT,
                                           cv2.CC_STAT_AREA)
    min_w = max(2, plan.min_cross_w // f)
    big, big_area = 0, -1
    for i in range(1, n):
        if st[i][width_] >= min_w and st[i][area_] > big_area:
            big, big_area = i, st[i][area_]
    if not big:
        return None
    # the arms either side of the followed tape belong to one crossing: take the widest
    # arm and every other blob (4 px wide or more) whose rows overlap it
    top, hgt = st[big][top_], st[big][height_]
    arms = [i for i in range(1, n) if st[i][top_] < top + hgt + 2
            and st[i][top_] + st[i][height_] > top - 2 and st[i][width_] >= 4]
    # their centre, area-weighted; each blob's centroid as OpenCV gives it for the whole
    # width: (sum of its columns + bx * area) / area, the column sum being an integer
    ce = cents.tolist()
    area = [float(st[i][area_]) for i in arms]
    xs = [(round(ce[i][0] * a) + bx * a) / a for i, a in zip(arms, area, strict=True)]
    us = sum(x * a for x, a in zip(xs, area, strict=True)) / sum(area)
    vs = sum((ce[i][1] + by) * a for i, a in zip(arms, area, strict=True)) / sum(area)
    sx, sy = w / ws, h / hs
    # the arms' box, in `labels` (x0, y0 ...) and in the reduced image (+ bx, by)
    x0 = min(st[i][left_] for i in arms)
    y0 = min(st[i][top_] for i in arms)
    x1 = max(st[i][left_] + st[i][width_] for i in arms)
    y1 = max(st[i][top_] + st[i][height_] for i in arms)
    box = labels[y0:y1, x0:x1]
    if len(arms) == 1:
        arm = box == arms[0]
    else:
        lut = np.zeros(n, np.bool_)
        lut[arms] = True
        # (as intp: OpenCV's stubs type the label image loosely)
        arm = lut[np.asarray(box, np.intp)]
    y0, y1, x0, x1 = y0 + by, y1 + by, x0 + bx, x1 + bx
    blocks: list[np.ndarray | None] = []
    for band in plan.bands:
        r0, r1 = max(band.lo // f, y0), min((band.hi - 1) // f + 1, y1)
        if r1 <= r0:
            blocks.append(None)                # the crossing is not in this band
            continue
        # its columns (1, else 0), grown back by 2 over the margin beside the kept tape
        col = np.zeros((1, ws), np.uint8)
        col[0, x0:x1] = arm[r0 - y0:r1 - y0].any(axis=0)
        col = cv2.dilate(col, _GROW_BACK)[0]
        full = np.repeat(col, f)[:w] if f > 1 else col
        if len(full) < w:
            full = np.pad(full, (0, w - len(full)), mode="edge")
        blocks.append(full)
    pts = None
    if cam is not None:
        floor = _floor_grid(cam.scaled_to((ws, hs)))
        z = floor.points[y0:y1, x0:x1][arm]               # in raster order
        step = max(1, len(z) // 400)
        if step > 1:
            z = z[::step].copy()
        if not floor.finite:
            z = z[np.isfinite(z.real)]
        pts = z.view(np.float64).reshape(-1, 2)
    return float((us + 0.5) * sx - 0.5), float((vs + 0.5) * sy - 0.5), pts, blocks


@dataclass(frozen=True)
class _FloorGrid:
    """A camera's floor point per pixel, and whether every pixel sees the floor.

    `points` is `pixel_grid()["floor"]` seen as (h, w) complex numbers x + iy: picking
    pixels by a mask is ~10 times faster on it than on the (h, w, 2) array.
    """

    points: np.ndarray
    finite: bool


_FLOOR_GRIDS: weakref.WeakKeyDictionary[CameraModel, _FloorGrid] = weakref.WeakKeyDictionary()


def _floor_grid(cam: CameraModel) -> _FloorGrid:
    """`cam.pixel_grid()["floor"]`, cached with its finiteness."""
    floor = _FLOOR_GRIDS.get(cam)
    if floor is None:
        grid = cam.pixel_grid()["floor"]
        floor = _FloorGrid(np.ascontiguousarray(grid).view(np.complex128)[..., 0],
                           bool(np.isfinite(grid[..., 0]).all()))
        _FLOOR_GRIDS[cam] = floor
    return floor


_LOG3 = math.log(3.0)      # a run 3x wider or narrower than the tape has quality 0


def _observe(found: list, crossing: tuple | None, cam: CameraModel | None, cfg: VisionConfig,
             plan: _Plan, thr: float, stamp: float | None, ycc: np.ndarray) -> LineObservation:
    """Assemble the observation: floor points, heading, offset, crossing distance, quality."""
    points: list[tuple[float, float]] = []
    runs: list[tuple[float, float, float]] = []
    scores: list[float] = []
    missing: list[int] = []
    on_floor: list[tuple] = []           # per hit: its (centre, left, right) on the floor
    for f, band in zip(found, plan.bands, strict=True):
        if f is None:
            missing.append(band.name)
            continue
        points.append((f[0], f[1]))
        runs.append((f[1], f[5], f[6]))
        scores.append(f[4] * min(1.0, max(0.0, f[3] / 20.0)))
        if cam is not None:
            on_floor.append(_floor_points(cam, f, band, ycc, cfg.tape_width_mm))
    lost = bool(missing)
    reason = None
    if missing:
        reason = ("no tape in row " if len(missing) == 1 else "no tape in rows ") + \
            " and ".join(str(r) for r in missing)
    points_mm = heading = offset = cross_mm = None
    if on_floor:
        if any(p is None for trio in on_floor for p in trio):
            lost, reason = True, reason or "a look-ahead row does not see the floor"
        else:
            points_mm = tuple(trio[0] for trio in on_floor)
            tape_mm = cfg.tape_width_mm
            for i, (_, a, z) in enumerate(on_floor):
                ratio = max(math.hypot(z[0] - a[0], z[1] - a[1]), 1e-6) / tape_mm
                scores[i] *= max(0.0, 1.0 - abs(math.log(ratio)) / _LOG3)
    if not lost and min(scores) < cfg.min_quality:
        worst = int(np.argmin(scores))
        lost, reason = True, (f"tape too faint or too narrow in row {plan.bands[worst].name} "
                              f"(quality {scores[worst]:.2f})")
    if cam is not None and not lost and points_mm is not None:
        if len(points_mm) == 2:              # the far one first (as sorted, stable)
            far, near = points_mm if points_mm[0][0] >= points_mm[1][0] else points_mm[::-1]
        else:
            far, near = sorted(points_mm, key=lambda p: -p[0])[:2]
        (xf, yf), (xn, yn) = far, near
        hd = math.atan2(yf - yn, xf - xn)
        heading = math.degrees(hd)
        offset = -math.sin(hd) * xn + math.cos(hd) * yn
    quality = 0.0 if lost else float(min(scores))
    cross_px = cross_deg = None
    if crossing is not None:
        cross_px = (crossing[0], crossing[1])
        if crossing[2] is not None and len(crossing[2]) >= 3:
            cross_mm, cross_deg = _crossing_distance(crossing[2], None if lost else points_mm,
                                                     cfg.tape_width_mm)
    return LineObservation(tuple(points), points_mm, heading, offset, crossing is not None,
                           cross_mm, quality, lost, reason, thr, cross_px, tuple(runs), stamp,
                           cross_deg)


def _floor_points(cam: CameraModel, f: tuple[float, ...], band: _Band, ycc: np.ndarray,
                  tape_mm: float) -> tuple:
    """(centre, left edge, right edge) on the floor for one band's run.

    A run much narrower than the tape has lost one edge: cut by the image border, or
    washed out by glare (the tape is paler and brighter on that side). The centre is then
    put half a tape width from the other edge.
    """
    u, v, left, right, s0, e0 = f[0], f[1], f[5], f[6], f[7], f[8]
    a, z = cam.unproject((left, v)), cam.unproject((right, v))
    if a is None or z is None:
        return None, a, z
    width = math.hypot(z[0] - a[0], z[1] - a[1])
    if 0 < width < tape_mm:
        half_px = 0.5 * tape_mm * (right - left) / width
        cut_l, cut_r = left <= -0.49, right >= cam.width - 0.51
        if cut_l != cut_r:
            u = right - half_px if cut_l else left + half_px
        elif width < 0.8 * tape_mm:
            side = _glared_side(ycc[band.lo:band.hi], int(s0), int(e0))
            if side:
                u = right - half_px if side < 0 else left + half_px
    return cam.unproject((u, v)), a, z


def _glared_side(rows: np.ndarray, s0: int, e0: int) -> int:
    """-1 or +1 when glare washed out the tape's left or right edge, else 0.

    Glare makes that side brighter and paler (lower Cr), and its edge soft: the Cr step
    there is much smaller than at the other edge.
    """
    w = rows.shape[1]
    a, z = max(s0 - 1, 0), min(e0 + 1, w)
    ycr = rows[:, a:z, :2].mean(axis=0)                  # per column: Y, Cr
    i0, i1 = s0 - a, e0 - 1 - a
    y_l, c_l = ycr[i0:i0 + 2].mean(axis=0).tolist()
    y_r, c_r = ycr[max(i0, i1 - 1):i1 + 1].mean(axis=0).tolist()
    if abs(y_l - y_r) >= 12.0 and abs(c_l - c_r) >= 8.0 and (y_l - y_r) * (c_r - c_l) > 0:
        return -1 if y_l > y_r else 1
    if s0 == 0 or e0 >= w:
        return 0
    step_l = float(ycr[i0, 1] - ycr[i0 - 1, 1])
    step_r = float(ycr[i1, 1] - ycr[i1 + 1, 1])
    if step_r < 0.4 * step_l and y_r >= y_l + 5.0:
        return 1
    if step_l < 0.4 * step_r and y_l >= y_r + 5.0:
        return -1
    return 0


#: A crossing's direction is taken when its visible floor patch is at least this many tape
#: widths long (a square patch, cut by the image border, has no direction to speak of).
MIN_CROSSING_LENGTH = 3.0


def _crossing_distance(pts: np.ndarray, line: tuple | None,
                       tape_mm: float) -> tuple[float, float | None]:
    """Forward distance where the crossing's centre line meets the followed line, and the
    crossing's direction (deg, −90..90, robot frame).

    The direction is the principal axis of the crossing's floor points; a crossing cut by
    the image's bottom edge to a patch hardly longer than the tape is wide (a corner's arm
    seen from ~200 mm) has no reliable axis: then no direction, and the distance is the
    patch's own (its centre, the tape running across)."""
    c = pts.mean(axis=0)
    d = pts - c
    sxx, syy, sxy = float(d[:, 0] @ d[:, 0]), float(d[:, 1] @ d[:, 1]), float(d[:, 0] @ d[:, 1])
    ang = 0.5 * math.atan2(2.0 * sxy, sxx - syy)       # principal axis: the crossing's direction
    along = d @ np.array([math.cos(ang), math.sin(ang)])
    least, most, _, _ = cv2.minMaxLoc(along)           # (one call for both)
    if float(most - least) < MIN_CROSSING_LENGTH * tape_mm:
        return float(c[0]), None
    deg = math.degrees(ang)
    if line is None:
        return float(c[0]), deg
    dx, dy = math.cos(ang), math.sin(ang)
    (px, py), (qx, qy) = line[0], line[1]
    ex, ey = qx - px, qy - py                          # followed line direction
    den = ex * dy - ey * dx
    if abs(den) < 1e-6 * math.hypot(ex, ey):
        return float(c[0]), deg
    t = ((c[0] - px) * dy - (c[1] - py) * dx) / den
    return float(px + t * ex), deg


def masks(image: np.ndarray, config: VisionConfig | None = None
          ) -> tuple[np.ndarray, np.ndarray, float]:
    """The thresholded and opened masks detect_line works on, and the threshold used."""
    cfg = config or VisionConfig()
    img = check_image(image)
    _, _, mask, opened, thr = _binarise(img, cfg, _plan(img.shape[1], img.shape[0], cfg))
    return mask, opened, thr
