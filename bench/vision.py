"""Vision benchmark: detect_line per frame at 160x120 and 640x480 against a naive port.

The full pipeline (Cr, threshold, opening, crossing, row scan, floor points, heading and
offset; decoding excluded) runs on rendered frames with noise, blur, glare and crossings.
The baseline, measured in the same run, is a direct port of the original program's
per-pixel loops (Cr per pixel, threshold, vertical 3-pixel erosion, 3x3 dilation and
erosion, first run from the left in rows 35 and 55) in plain Python; it is slow, so it
runs on fewer frames. Run: `.venv/bin/python bench/vision.py [--frames N]`.

Targets (issue 3): median <= 0.2 ms at 160x120, <= 2 ms at 640x480, >= 50x the naive port.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gridbt.hw.interfaces import Pose  # noqa: E402
from gridbt.hw.sim.render import FloorSpec, render_view  # noqa: E402
from gridbt.perception.camera import CameraModel, load_default  # noqa: E402
from gridbt.perception.detector import detect_line  # noqa: E402

TARGET_MS = {(160, 120): 0.2, (640, 480): 2.0}
MIN_RATIO = 50.0


def lab_tape() -> np.ndarray:
    """The 3x3 lab grid's edges, world mm."""
    segs = []
    for i in range(3):
        segs.append([[0.0, i * 1000.0], [2000.0, i * 1000.0]])
        segs.append([[i * 1000.0, 0.0], [i * 1000.0, 2000.0]])
    return np.array(segs)


def frames(cam: CameraModel, n: int, seed: int = 0) -> list[np.ndarray]:
    """Varied frames along the A->D edge: offsets, headings, crossings, noise, glare."""
    rng = np.random.default_rng(seed)
    tape, out = lab_tape(), []
    for _ in range(n):
        pose = Pose(rng.uniform(-60, 60), rng.uniform(0, 1000), 90 + rng.uniform(-12, 12))
        out.append(render_view(cam, pose, FloorSpec(), tape, rng=rng,
                               noise_std=rng.uniform(0, 5), blur_px=rng.uniform(0, 1),
                               brightness=rng.uniform(0.8, 1.2), glare=int(rng.integers(0, 2))))
    return out


def naive_detect(image: np.ndarray, rows: tuple[int, int]) -> list[float | None]:
    """The original's loops, pixel by pixel: Cr, threshold, erode (vertical 3), dilate
    3x3, erode 3x3, then the middle of the first run from the left in each row."""
    h, w = image.shape[:2]
    px = image.tolist()
    mask = [[0] * w for _ in range(h)]
    for y in range(h):
        row, mrow = px[y], mask[y]
        for x in range(w):
            b, g, r = row[x]
            lum = 0.299 * r + 0.587 * g + 0.114 * b
            cr = (r - lum) * 0.713 + 128.0
            mrow[x] = 1 if cr >= 174.0 else 0

    def morph(src: list[list[int]], dy: range, dx: range, want: int) -> list[list[int]]:
        dst = [[0] * w for _ in range(h)]
        for y in range(h):
            for x in range(w):
                v = 1 - want
                hit = False
                for j in dy:
                    yy = y + j
                    if yy < 0 or yy >= h:
                        continue
                    for i in dx:
                        xx = x + i
                        if 0 <= xx < w and src[yy][xx] == want:
                            hit = True
                            break
                    if hit:
                        break
                v = want if hit else 1 - want
                dst[y][x] = v
        return dst

    eroded = morph(mask, range(-1, 2), range(0, 1), 0)          # any 0 in the column -> 0
    dilated = morph(eroded, range(-1, 2), range(-1, 2), 1)     # any 1 around -> 1
    opened = morph(dilated, range(-1, 2), range(-1, 2), 0)
    out: list[float | None] = []
    for r in rows:
        row = opened[r]
        start = None
        centre = None
        for x in range(w):
            if row[x] and start is None:
                start = x
            elif not row[x] and start is not None:
                centre = (start + x - 1) / 2.0
                break
        if start is not None and centre is None:
            centre = (start + w - 1) / 2.0
        out.append(centre)
    return out


def time_ms(fn, items: list, repeat: int) -> list[float]:
    """Per-call wall times (ms), cycling through `items` `repeat` calls in all."""
    times = []
    for k in range(repeat):
        item = items[k % len(items)]
        t0 = time.perf_counter()
        fn(item)
        times.append((time.perf_counter() - t0) * 1000.0)
    return times


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2000, help="detect_line calls per size")
    ap.add_argument("--naive", type=int, default=0,
                    help="naive calls per size (default 20 at 160x120, 3 at 640x480)")
    args = ap.parse_args(argv)
    lab = load_default()
    ok = True
    print(f"{'size':>8} {'gridbt median':>14} {'p90':>8} {'naive median':>13} {'ratio':>8}"
          f"  target")
    for size in ((160, 120), (640, 480)):
        cam = lab.scaled_to(size)
        imgs = frames(cam, 50)
        rows = tuple(int(round((r + 0.5) * size[1] / 120 - 0.5)) for r in (35, 55))
        for img in imgs[:5]:
            detect_line(img, lab)                                   # warm the caches
        fast = time_ms(lambda im: detect_line(im, lab), imgs, args.frames)
        n_naive = args.naive or (20 if size == (160, 120) else 3)
        slow = time_ms(lambda im, rows=rows: naive_detect(im, rows), imgs, n_naive)
        med, p90 = statistics.median(fast), float(np.percentile(fast, 90))
        naive_med = statistics.median(slow)
        ratio = naive_med / med
        passed = med <= TARGET_MS[size] and ratio >= MIN_RATIO
        ok &= passed
        print(f"{size[0]:>4}x{size[1]:<3} {med:>11.3f} ms {p90:>5.3f} ms {naive_med:>10.1f} ms "
              f"{ratio:>7.0f}x  <= {TARGET_MS[size]} ms, >= {MIN_RATIO:.0f}x: "
              f"{'ok' if passed else 'MISSED'}")
        print(f"         ({len(fast)} gridbt calls, {len(slow)} naive calls)")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
