"""Speed regulation: every limit on the speed a skill may command, in one place.

The ramps toward a set-point (`toward`), the stop profile (`stop_speed`, `landing_speed`
with its approach zone), the limit for an old frame (`age_speed`) and for being off the
line (`speed_factor`).
"""

from __future__ import annotations

import math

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


def landing_speed(config: ControlConfig, remaining_mm: float, speed_mm_s: float,
                  tick_s: float = 0.0) -> float:
    """The set-point that lands the body on a stop `remaining_mm` ahead (mm/s).

    The body follows its set-point about `body_lag_s` late (and a set-point holds for a
    tick), so the profile brakes for where the body will be then (remaining − v·(lag +
    tick/2), v the body's speed); within `approach_mm` of the stop it is at most
    `approach_speed_mm_s` (the crossing at the stop is seen slowly), reached on the same
    braking. Zero once the stop (less `stop_margin_mm`) is reached.
    """
    cfg = config
    rem = remaining_mm - cfg.stop_margin_mm
    if rem <= 0:
        return 0.0
    lead = rem - max(speed_mm_s, 0.0) * (cfg.body_lag_s + tick_s / 2.0)
    v = math.sqrt(2.0 * cfg.decel_mm_s2 * max(lead, 0.0))
    v_app = math.sqrt(cfg.approach_speed_mm_s ** 2
                      + 2.0 * cfg.decel_mm_s2 * max(0.0, rem - cfg.approach_mm))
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
