"""What the camera does to the light that reaches it: exposure, white balance and lens
fall-off, glare, blur, sensor noise and JPEG (`finish_frame`).

Shared by both renderers (gridbt's `gridbt.hw.sim.render` and MuJoCo's
`gridbt.hw.sim.mjrender`), so that they differ only in how the scene becomes an image.
Vectorised (numpy, OpenCV).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import cv2
import numpy as np

_F = np.float32


def _glare_spots(glare: int | Sequence | None, w: int, h: int,
                 rng: np.random.Generator) -> list[tuple[float, float, float, float]]:
    if glare is None:
        return []
    if isinstance(glare, int | np.integer):
        return [(float(rng.uniform(0, w)), float(rng.uniform(0, h)),
                 float(rng.uniform(0.06, 0.2) * w), float(rng.uniform(0.3, 0.7)))
                for _ in range(int(glare))]
    return [tuple(float(v) for v in spot) for spot in glare]  # type: ignore[misc]


def finish_frame(img: np.ndarray, rng: np.random.Generator, *, covered: bool = False,
                 noise_std: float = 0.0, blur_px: float = 0.0, brightness: float = 1.0,
                 glare: int | Sequence[tuple[float, float, float, float]] | None = None,
                 jpeg_quality: int | None = None,
                 gains: tuple[float, float, float] | None = None,
                 image_gradient: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """What the camera does to the light it gets (float32 BGR, HxWx3): exposure
    (brightness), white balance and lens fall-off, glare, blur, sensor noise, JPEG. Shared
    by both renderers (`render_view` and the MuJoCo one), so they differ only in the scene's
    image formation. Returns uint8 BGR."""
    h_out, w_out = img.shape[:2]
    if not covered:
        if brightness != 1.0:
            img *= _F(brightness)
        if gains is not None or image_gradient != (0.0, 0.0):
            scale = _gradient(w_out, h_out, float(image_gradient[0]), float(image_gradient[1]))
            g = np.asarray(gains if gains is not None else (1.0, 1.0, 1.0), dtype=_F)
            img *= scale[..., None] * g[None, None, :]
    for u0, v0, radius, strength in _glare_spots(glare, w_out, h_out, rng):
        vv, uu = np.ogrid[0:h_out, 0:w_out]
        r2 = ((uu - u0) ** 2 + (vv - v0) ** 2).astype(_F)
        img += (_F(255.0 * strength) * np.exp(r2 * _F(-0.5 / max(radius, 0.5) ** 2)))[..., None]
    if blur_px > 0:
        img = np.asarray(cv2.GaussianBlur(img, (0, 0), float(blur_px)), dtype=_F)
    if noise_std > 0:
        noise = np.empty_like(img)
        cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
        cv2.randn(noise, (0.0, 0.0, 0.0), (float(noise_std),) * 3)  # type: ignore[call-overload]
        img += noise
    out = np.clip(img, 0, 255).astype(np.uint8) if img.dtype != np.uint8 else img
    if jpeg_quality is not None:
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
        out = np.asarray(cv2.imdecode(buf, cv2.IMREAD_COLOR), dtype=np.uint8)
    return out


@functools.lru_cache(maxsize=16)
def _gradient(w: int, h: int, across: float, down: float) -> np.ndarray:
    """(h, w) brightness factors: `across` from the left to the right edge, `down` top→bottom."""
    u = np.linspace(-0.5, 0.5, w, dtype=_F)[None, :]
    v = np.linspace(-0.5, 0.5, h, dtype=_F)[:, None]
    out = np.clip(_F(1.0) + _F(across) * u + _F(down) * v, 0.05, None).astype(_F)
    out.setflags(write=False)
    result: np.ndarray = out
    return result


__all__ = ["finish_frame"]
