"""Mission sections `guards:` and `replan:`: thresholds of the guards and gains of recovery.

Plain dataclasses (no py_trees) so that loading a mission does not load the tree.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from gridbt.config.schema import doc


@dataclass(frozen=True)
class GuardsConfig:
    """Mission section `guards:`: thresholds of the guards and of line-loss recovery."""

    battery_type: Literal["lead", "nimh", "auto"] = doc(
        "the battery's chemistry, which sets the limit when battery_min_v is not given: "
        "lead (two 12 V lead batteries: motor sleep 22.5 V), nimh (REC's NiMH packs: full "
        "21.6 V, sleep 21.0 V) or auto (the robot's own batteryType where it reports one, "
        "else lead)", "lead")
    battery_min_v: float | None = doc("battery low below this, V (default: the sleep "
                                      "voltage of battery_type)", None, gt=0)
    battery_debounce_s: float = doc("battery low when the median of the last 2× this time is "
                                    "below battery_min_v (a clean drop trips after this "
                                    "long)", 2.0, ge=0, le=600)
    line_coast_mm: float = doc(
        "a lost line is coasted this far on odometry and the last line (a gap in the tape, "
        "a start where no tape is in view yet) before the recovery sweep, mm. Default: a "
        "200 mm gap at 400 mm/s plus a frame's latency of travel", 400.0, gt=0)
    line_lost_s: float = doc("…and at most this long (a robot that hardly moves), s", 3.0,
                             gt=0)
    recovery_s: float = doc("recovery sweep time before failing with 'line lost'", 4.0, gt=0)
    recovery_sweep_deg: float = doc("half-width of the recovery sweep", 25.0, gt=0, le=90)
    obstacle_m: float = doc("obstacle nearer than this on a forward sensor", 0.25, gt=0)
    obstacle_wait_s: float = doc("wait this long for an obstacle to clear", 5.0, ge=0)
    obstacle_debounce: int = doc("near readings among a sensor's last 2n−1 (their median) "
                                 "before the guard trips", 3, ge=1, le=50)
    sensor_radius_mm: float = doc("the IR sensors sit this far from the robot centre, mm", 185.0,
                                  ge=0)
    stall_s: float = doc(
        "a motion is stalled when it is commanded (over 20 mm/s or 5 deg/s) this long "
        "while the robot's odometry (its encoders) moved under 5 mm and 1.5 deg, s; 0: "
        "never", 2.0, ge=0, le=60)
    bump_hold_s: float = doc(
        "after a bump the robot itself ignores motion this long (REC's daemon: 1 s): the "
        "stall guard does not count that time and a back-off waits it out, s", 1.0, ge=0,
        le=10)
    on_collision: Literal["stop", "replan"] = doc(
        "on a bumper contact: stop the mission, or back off, block the edge and re-plan",
        "stop")


@dataclass(frozen=True)
class ReplanConfig:
    """Mission section `replan:`: re-planning around obstacles and the back-off that precedes it."""

    max: int = doc("re-plans allowed in one mission", 5, ge=0)
    clear_hold_s: float = doc("an obstacle counts as gone once the way is clear this long "
                              "after it was seen, s", 0.3, ge=0)
    back_speed_mm_s: float = doc("speed when backing off to the node just left, mm/s", 120.0,
                                 gt=0)
    back_min_speed_mm_s: float = doc("creep speed at the end of the back-off, mm/s", 20.0, gt=0)
    back_decel_mm_s2: float = doc("braking of the back-off's stop profile, mm/s²", 300.0, gt=0)
    back_lateral_gain_per_s: float = doc("backing off: vy = gain·tape offset, 1/s", 1.5, ge=0)
    back_max_vy_mm_s: float = doc("limit of the lateral correction while backing off, mm/s",
                                  40.0, ge=0)
    back_heading_gain_per_s: float = doc("backing off: ω = −gain·heading change since the "
                                         "back-off began, 1/s", 2.0, ge=0)


#: the motor sleep voltage of each chemistry (Festo's lead limit; REC's daemon for NiMH)
SLEEP_V = {"lead": 22.5, "nimh": 21.0}


def battery_limit_v(guards: GuardsConfig, reported: str | None = None) -> float:
    """The battery-low limit: `battery_min_v` when given, else the sleep voltage of the
    chemistry (`auto`: the robot's reported `batteryType` when it names NiMH, else lead)."""
    if guards.battery_min_v is not None:
        return guards.battery_min_v
    kind = guards.battery_type
    if kind == "auto":
        kind = "nimh" if reported is not None and "nimh" in reported.lower() else "lead"
    return SLEEP_V[kind]
