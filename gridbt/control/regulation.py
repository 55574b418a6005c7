"""Speed regulation: every limit on the speed a skill may command, in one place.

The ramps toward a set-point (`toward`), the stop profile (`stop_speed`, `landing_speed`
with its approach zone), the limit for an old frame (`age_speed`) and for being off the
line (`speed_factor`), the edge rules (`edge_limit`) and the collision slow-down
(`gridbt.control.collision`). The skills call `speed_cap` once per tick for the limits
from outside the follower; the follower composes its target with `target_speed`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from gridbt.control.collision import ir_limit
from gridbt.control.config import ControlConfig


def toward(current: float, target: float, max_up: float, max_down: float | None = None
            ) -> float:
    """Move `current` toward `target` by at most `max_up` away from zero (speeding up) and
    `max_down` toward it (default: the same)."""
    down = max_up if max_down is None else max_down
    if abs(target) >= abs(current) and target * current >= 0:
        step = max_up
    else:
        step = down
    if target > current + step:
        return current + step
    if target < current - step:
        return current - step
    return target


def stop_speed(remaining_mm: float, decel_mm_s2: float, creep_mm_s: float) -> float:
    """Highest speed that can still brake to rest in `remaining_mm` (creep until there)."""
    if remaining_mm <= 0:
        return 0.0
    return max(creep_mm_s, math.sqrt(2.0 * decel_mm_s2 * remaining_mm))


def camera_approach(config: ControlConfig, frame_interval_s: float | None
                    ) -> tuple[float, float]:
    """The approach zone's (speed mm/s, length mm) for a camera that delivers a frame every
    `frame_interval_s` (None: not known yet): at most `approach_speed_mm_s`, and slow
    enough that `evidence_sightings` frames fall while the stop node crosses the part of
    the view where its crossing counts (from `relocalise_from_mm` ahead down to the view's
    near edge, `APPROACH_NEAR_MM`: one frame interval each, and one for the phase); when
    that slows it, the zone starts where that part of the view begins."""
    cfg = config
    if frame_interval_s is None or frame_interval_s <= 0:
        return cfg.approach_speed_mm_s, cfg.approach_mm
    window = max(cfg.relocalise_from_mm - APPROACH_NEAR_MM, 50.0)
    need = window / ((cfg.evidence_sightings + 1) * frame_interval_s)
    if need >= cfg.approach_speed_mm_s:
        return cfg.approach_speed_mm_s, cfg.approach_mm
    return max(need, cfg.min_speed_mm_s), max(cfg.approach_mm, cfg.relocalise_from_mm)


#: the camera's near edge: no crossing is seen nearer than this ahead, mm (the lab camera:
#: ~200-250)
APPROACH_NEAR_MM = 250.0


def landing_speed(config: ControlConfig, remaining_mm: float, speed_mm_s: float,
                  tick_s: float = 0.0, frame_interval_s: float | None = None) -> float:
    """The set-point that lands the body on a stop `remaining_mm` ahead (mm/s).

    The body follows its set-point about `body_lag_s` late (and a set-point holds for a
    tick), so the profile brakes for where the body will be then (remaining − v·(lag +
    tick/2), v the body's speed); within `approach_mm` of the stop it is at most
    `approach_speed_mm_s` (the crossing at the stop is seen slowly; slower for a slow
    camera: `camera_approach`), reached on the same braking. Zero once the stop (less
    `stop_margin_mm`) is reached.
    """
    cfg = config
    rem = remaining_mm - cfg.stop_margin_mm
    if rem <= 0:
        return 0.0
    lead = rem - max(speed_mm_s, 0.0) * (cfg.body_lag_s + tick_s / 2.0)
    v = math.sqrt(2.0 * cfg.decel_mm_s2 * max(lead, 0.0))
    app_v, app_mm = camera_approach(cfg, frame_interval_s)
    v_app = math.sqrt(app_v ** 2 + 2.0 * cfg.decel_mm_s2 * max(0.0, rem - app_mm))
    return max(cfg.min_speed_mm_s, min(v, v_app))


def age_speed(config: ControlConfig, age_s: float | None) -> float:
    """The speed limit for the age of the newest frame: cruise while fresh, then falling
    smoothly (halved `frame_age_half_s` past `fresh_frame_s`, a third another half later…)."""
    cfg = config
    if age_s is None or age_s <= cfg.fresh_frame_s:
        return cfg.speed_mm_s
    return cfg.speed_mm_s / (1.0 + (age_s - cfg.fresh_frame_s) / cfg.frame_age_half_s)


def speed_factor(config: ControlConfig, heading_deg: float, offset_mm: float) -> float:
    """Cruise-speed fraction for the current heading error and offset (1 when on the line)."""
    h = max(0.0, abs(heading_deg) - config.heading_deadband_deg) / config.heading_half_deg
    e = max(0.0, abs(offset_mm) - config.offset_deadband_mm) / config.offset_half_mm
    return 1.0 / (1.0 + h + e)


def least(a: float | None, b: float | None) -> float | None:
    """The smaller of two limits (None: no limit)."""
    if a is None:
        return b
    return a if b is None else min(a, b)


def edge_limit(config: ControlConfig, limits_mm_s: Sequence[float | None],
               starts_mm: Sequence[float], k: int, travelled_mm: float) -> float | None:
    """The speed the edge limits of a run allow on its edge k, mm/s (None: no limit).

    This edge's own limit, and for each limited edge j further along the run (starting at
    `starts_mm[j]` along it) the speed that still brakes to its limit before it begins
    (`decel_mm_s2`, less the body's lag at cruise speed).
    """
    cfg = config
    out: float | None = None
    for j in range(k, len(limits_mm_s)):
        lim = limits_mm_s[j]
        if lim is None:
            continue
        v = lim
        if j > k:
            room = starts_mm[j] - travelled_mm - cfg.body_lag_s * cfg.speed_mm_s
            v = math.sqrt(lim * lim + 2.0 * cfg.decel_mm_s2 * max(0.0, room))
        out = least(out, v)
    return out


@dataclass(frozen=True)
class SpeedCap:
    """What limits a skill's speed this tick, composed once (`speed_cap`).

    `forward_mm_s` caps the follower's forward speed (the IR slow-down and the braking for
    the edges ahead: the follower adds its own landing, frame-age and off-line limits);
    `planar_mm_s` caps the whole set-point's speed, lateral correction included (the
    current edge's own rule).
    """

    forward_mm_s: float | None = None
    planar_mm_s: float | None = None

    def apply(self, vx: float, vy: float) -> tuple[float, float]:
        """(vx, vy) scaled down to `planar_mm_s` when faster."""
        speed = math.hypot(vx, vy)
        if self.planar_mm_s is not None and speed > self.planar_mm_s:
            return vx * self.planar_mm_s / speed, vy * self.planar_mm_s / speed
        return vx, vy


def speed_cap(config: ControlConfig, *, limits_mm_s: Sequence[float | None],
              starts_mm: Sequence[float], k: int, travelled_mm: float,
              distances_m: Sequence[float], obstacle_m: float) -> SpeedCap:
    """Every limit from outside the follower on edge k of a run: edge rules (this edge and
    the braking for those ahead) and the collision slow-down."""
    forward = least(ir_limit(config, distances_m, obstacle_m),
                    edge_limit(config, limits_mm_s, starts_mm, k, travelled_mm))
    return SpeedCap(forward, limits_mm_s[k])


def target_speed(config: ControlConfig, *, heading_deg: float, offset_mm: float,
                 frame_age_s: float | None, limit_mm_s: float | None,
                 remaining_mm: float | None, body_mm_s: float, tick_s: float,
                 frame_interval_s: float | None = None) -> float:
    """The follower's forward speed target: the least of cruise (reduced off the line),
    the limit for the newest frame's age, `limit_mm_s` (a `SpeedCap.forward_mm_s`) and the
    landing profile for a stop `remaining_mm` ahead (None: no stop planned)."""
    v = config.speed_mm_s * speed_factor(config, heading_deg, offset_mm)
    v = min(v, age_speed(config, frame_age_s))
    if limit_mm_s is not None:
        v = min(v, limit_mm_s)
    if remaining_mm is not None:
        v = min(v, landing_speed(config, remaining_mm, body_mm_s, tick_s, frame_interval_s))
    return v
