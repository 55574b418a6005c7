"""Robot-side velocity shaping as REC's `controld3` (Robotino 3 and 4) does it.

The daemon does not obey a drive command literally (`IOCom::set_omnidrive` and
`IOCom::updateOmnidrive`, defaults of `controld3.conf`): every command (vx, vy, ω) is
scaled by the robot's speed setting (normal 1, medium 0.75, slow 0.5, snake 0.25), each
component is clamped (vx and vy to 0.8 m/s, ω to 180·0.0175 rad/s), and 50 times a second
each component moves toward its set-point by at most its ramp (0.4 m/s² up and down for vx
and vy, 180·0.0175 rad/s² for ω). A drive timeout sets the set-point to zero, which is
then ramped down the same way. The REST emulator and the simulator
(`sim.body.robot_shaping: robotino4`) put this between the command and the wheels.
"""

from __future__ import annotations

import math

from gridbt.hw.interfaces import MotionLimits

SPEED_SETTINGS = {"normal": 1.0, "medium": 0.75, "slow": 0.5, "snake": 0.25}
TRANSMIT_HZ = 50.0
#: controld3 turns degrees into radians with this factor (not π/180)
DEG = 0.0175
#: controld3.conf: velocityaccel / velocitydeaccel m/s², vxmax / vymax m/s, rotaccel /
#: rotdeaccel deg/s², omegamax deg/s
ACCEL_M_S2, MAX_M_S, ROT_ACCEL_DEG_S2, MAX_OMEGA_DEG_S = 0.4, 0.8, 180.0, 180.0
#: the same in gridbt's units, for the control config to stay within
ROBOTINO4_LIMITS = MotionLimits(accel_mm_s2=ACCEL_M_S2 * 1000.0, speed_mm_s=MAX_M_S * 1000.0,
                                alpha_deg_s2=ROT_ACCEL_DEG_S2,
                                omega_deg_s=math.degrees(MAX_OMEGA_DEG_S * DEG))


def _toward(value: float, target: float, step: float) -> float:
    if target >= value:
        return min(target, value + step)
    return max(target, value - step)


class Controld3Shaper:
    """Set-point in (`command`, SI units), shaped velocity out (`advance_to(t)`): scale,
    clamp, and a ramp stepped at 50 Hz on the caller's clock."""

    def __init__(self, speed_setting: str = "normal") -> None:
        if speed_setting not in SPEED_SETTINGS:
            raise ValueError(f"speed setting must be one of {', '.join(SPEED_SETTINGS)}, "
                             f"got {speed_setting!r}")
        self.speed_setting = speed_setting
        self.scale = SPEED_SETTINGS[speed_setting]
        self._set = (0.0, 0.0, 0.0)
        self.velocity = (0.0, 0.0, 0.0)
        self._t: float | None = None

    def command(self, vx: float, vy: float, omega: float) -> None:
        """A drive command (m/s, m/s, rad/s): scaled by the speed setting and clamped."""
        k = self.scale
        self._set = (max(-MAX_M_S, min(MAX_M_S, k * vx)), max(-MAX_M_S, min(MAX_M_S, k * vy)),
                     max(-MAX_OMEGA_DEG_S * DEG, min(MAX_OMEGA_DEG_S * DEG, k * omega)))

    def advance_to(self, t: float) -> tuple[float, float, float]:
        """Step the ramp at 50 Hz up to time t (s); the velocity then (m/s, m/s, rad/s)."""
        if self._t is None:
            self._t = t
        dv, dw = ACCEL_M_S2 / TRANSMIT_HZ, ROT_ACCEL_DEG_S2 * DEG / TRANSMIT_HZ
        while self._t + 1.0 / TRANSMIT_HZ <= t + 1e-12:
            self._t += 1.0 / TRANSMIT_HZ
            vx, vy, w = self.velocity
            sx, sy, sw = self._set
            self.velocity = (_toward(vx, sx, dv), _toward(vy, sy, dv), _toward(w, sw, dw))
        return self.velocity
