"""Collision slow-down: slow enough to stop short of what the forward IR sensors see.

The one definition of the forward sensors (the obstacle guard reads the same ones).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from gridbt.control.config import ControlConfig

#: The IR sensors that look ahead, at −40°, 0° and +40° from forward (Robotino numbering).
FORWARD_SENSORS = (8, 0, 1)
FORWARD_ANGLES_DEG = (-40.0, 0.0, 40.0)
#: The reading (m) that means "nothing seen": the sensors read up to ~0.4 m.
IR_CLEAR_M = 0.40


def ir_limit(config: ControlConfig, distances_m: Sequence[float], obstacle_m: float
             ) -> float | None:
    """The speed that still stops short of the nearest forward reading, mm/s (None: clear).

    The sensors read up to ~0.4 m, the obstacle guard trips at `obstacle_m`; between the
    two the speed is the one that brakes (`decel_mm_s2`, less the body's lag and the
    guard's few readings) in what is left.
    """
    if not distances_m:
        return None
    near = min(distances_m[i] for i in FORWARD_SENSORS if i < len(distances_m))
    if near >= IR_CLEAR_M:
        return None
    room = max(0.0, (near - obstacle_m) * 1000.0)
    cfg = config
    lag = cfg.body_lag_s + 0.15       # the lag, and the guard's few readings
    v = cfg.decel_mm_s2 * (math.sqrt(lag * lag + 2.0 * room / cfg.decel_mm_s2) - lag)
    return max(cfg.min_speed_mm_s, v)
