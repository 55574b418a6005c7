"""The picture of a detection for `gridbt vision`: masks, runs, crossing, floor points."""

from __future__ import annotations

import cv2
import numpy as np

from gridbt.perception.detector import masks
from gridbt.perception.observation import LineObservation, VisionConfig

ORANGE = (0, 140, 255)


_FONT, _SCALE = cv2.FONT_HERSHEY_SIMPLEX, 0.45


def _label(img: np.ndarray, text: str, at: tuple[int, int], colour: tuple[int, int, int],
           taken: list[tuple[int, int, int, int]]) -> None:
    """Text on a dark box beside the point `at`: right of it, else left, above or below,
    kept inside the image and off the boxes already drawn (`taken`, updated)."""
    (tw, th), base = cv2.getTextSize(text, _FONT, _SCALE, 1)
    bw, bh = tw + 6, th + base + 4
    h, w = img.shape[:2]
    x, y = at
    options = [(x + 8, y - bh // 2), (x - 8 - bw, y - bh // 2), (x - bw // 2, y - 10 - bh),
               (x - bw // 2, y + 10), (x + 8, y - bh - 6), (x + 8, y + 6)]
    box = None
    for ox, oy in options:
        ox, oy = min(max(0, ox), w - bw), min(max(0, oy), h - bh)
        cand = (ox, oy, ox + bw, oy + bh)
        if not any(cand[0] < t[2] and t[0] < cand[2] and cand[1] < t[3] and t[1] < cand[3]
                   for t in taken):
            box = cand
            break
    if box is None:  # everything taken: first choice, clamped
        ox, oy = min(max(0, options[0][0]), w - bw), min(max(0, options[0][1]), h - bh)
        box = (ox, oy, ox + bw, oy + bh)
    taken.append(box)
    cv2.rectangle(img, box[:2], (box[2] - 1, box[3] - 1), (0, 0, 0), cv2.FILLED)
    cv2.putText(img, text, (box[0] + 3, box[3] - base - 2), _FONT, _SCALE, colour, 1,
                cv2.LINE_AA)


def _status_bar(img: np.ndarray, text: str, colour: tuple[int, int, int]) -> None:
    """One line of text on a black band across the bottom of the image."""
    (_, th), base = cv2.getTextSize(text, _FONT, _SCALE, 1)
    h = img.shape[0]
    top = h - th - base - 8
    cv2.rectangle(img, (0, top), (img.shape[1] - 1, h - 1), (0, 0, 0), cv2.FILLED)
    cv2.putText(img, text, (6, h - base - 4), _FONT, _SCALE, colour, 1, cv2.LINE_AA)


def draw_overlay(image: np.ndarray, obs: LineObservation,
                 config: VisionConfig | None = None) -> np.ndarray:
    """A picture of the detection: tape mask, runs in orange, crossing, floor points in mm."""
    mask, opened, _ = masks(image, config)
    h, w = image.shape[:2]
    s = max(1, int(round(640 / w)))
    big = cv2.resize(image, (w * s, h * s), interpolation=cv2.INTER_NEAREST)
    up = cv2.resize(opened, (w * s, h * s), interpolation=cv2.INTER_NEAREST) > 0
    removed = cv2.resize(cv2.subtract(mask, opened), (w * s, h * s),
                         interpolation=cv2.INTER_NEAREST) > 0
    out = big.astype(np.float32)
    out[up] = 0.45 * out[up] + 0.55 * np.array([255.0, 255.0, 255.0])
    out[removed] = 0.45 * out[removed] + 0.55 * np.array([255.0, 0.0, 255.0])
    out = out.astype(np.uint8)
    for v, left, right in obs.runs_px:
        y = int(round((v + 0.5) * s))
        cv2.line(out, (int(round((left + 0.5) * s)), y), (int(round((right + 0.5) * s)), y),
                 ORANGE, max(1, s // 2))
    status = f"LOST: {obs.reason}" if obs.lost else (
        f"quality {obs.quality:.2f}" + ("" if obs.heading_deg is None else
                                        f"  heading {obs.heading_deg:+.1f} deg"
                                        f"  offset {obs.offset_mm:+.1f} mm"))
    _status_bar(out, status, (80, 80, 255) if obs.lost else (0, 255, 0))
    (_, th), base = cv2.getTextSize(status, _FONT, _SCALE, 1)
    taken = [(0, h * s - th - base - 8, w * s, h * s)]       # labels stay off the bar
    marks = []
    for i, (u, v) in enumerate(obs.points_px):
        c = (int(round((u + 0.5) * s)), int(round((v + 0.5) * s)))
        cv2.circle(out, c, 2 * s, (0, 255, 0), 1, cv2.LINE_AA)
        taken.append((c[0] - 2 * s, c[1] - 2 * s, c[0] + 2 * s, c[1] + 2 * s))
        if obs.points_mm is not None and i < len(obs.points_mm):
            x_mm, y_mm = obs.points_mm[i]
            marks.append((f"{x_mm:.0f}, {y_mm:.0f} mm", c, (0, 255, 0)))
    if obs.crossing_px is not None:
        c = (int(round((obs.crossing_px[0] + 0.5) * s)), int(round((obs.crossing_px[1] + 0.5) * s)))
        cv2.drawMarker(out, c, (255, 255, 0), cv2.MARKER_CROSS, 6 * s, 2)
        taken.append((c[0] - 3 * s, c[1] - 3 * s, c[0] + 3 * s, c[1] + 3 * s))
        label = "crossing" if obs.crossing_distance_mm is None \
            else f"crossing {obs.crossing_distance_mm:.0f} mm"
        marks.append((label, c, (255, 255, 0)))
    for text, c, colour in marks:
        _label(out, text, c, colour, taken)
    return out
