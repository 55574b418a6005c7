"""Set-points every robot base refuses before they reach a thread or a wire.

A velocity must be finite and within what any Robotino could drive; motor speeds (the
wheel check) within what the I/O board's speed byte can carry (255 × 27 rpm). A refused
set-point raises BaseError in the caller's tick, so the executive's safe stop follows;
the adapter itself stays healthy.
"""

from __future__ import annotations

import math

from gridbt.errors import BaseError

#: ten times what any Robotino drives (~1 m/s, ~180 °/s): a value past these is a bug
MAX_SPEED_MM_S = 10000.0
MAX_OMEGA_DEG_S = 3600.0
MAX_MOTOR_RPM = 255 * 27.0


def _numbers(link: str, what: str, values: tuple[object, ...]) -> tuple[float, float, float]:
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise BaseError(f"{link}: {what} {_show(values)} refused: not finite numbers")
        out.append(float(v))
    return out[0], out[1], out[2]


def _show(values: tuple[object, ...]) -> str:
    return "(" + ", ".join(f"{v:g}" if isinstance(v, float) else repr(v)[:20]
                           for v in values) + ")"


def checked_velocity(link: str, vx: object, vy: object, omega: object
                     ) -> tuple[float, float, float]:
    """(vx, vy, omega) as floats, or BaseError naming the link and the bound."""
    v = _numbers(link, "velocity set-point", (vx, vy, omega))
    if math.hypot(v[0], v[1]) > MAX_SPEED_MM_S or abs(v[2]) > MAX_OMEGA_DEG_S:
        raise BaseError(f"{link}: velocity set-point {_show(v)} refused: out of range "
                        f"(at most {MAX_SPEED_MM_S:g} mm/s and {MAX_OMEGA_DEG_S:g} deg/s)")
    return v


def checked_rpm(link: str, rpm0: object, rpm1: object, rpm2: object
                ) -> tuple[float, float, float]:
    """Motor speeds as floats, or BaseError naming the link and the bound."""
    v = _numbers(link, "motor set-point", (rpm0, rpm1, rpm2))
    if max(abs(x) for x in v) > MAX_MOTOR_RPM:
        raise BaseError(f"{link}: motor set-point {_show(v)} refused: out of range (at most "
                        f"{MAX_MOTOR_RPM:g} rpm)")
    return v
