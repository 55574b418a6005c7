"""The mission's `control:` section: speeds, limits, the landing, latency, turns.

Its own module so that whoever only needs the numbers (the mission loader, the `fastest`
planner, the reference generator) does not import the controllers.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

from gridbt.config.schema import doc
from gridbt.hw.interfaces import MotionLimits


@dataclass(frozen=True)
class ControlConfig:
    """Mission section `control:`; the `fastest` planner reads the same speeds.

    Defaults are set for a Robotino in the lab (about 1 m/s and 2 m/s² at its motors, a
    velocity response of ~0.1 s, omniwheels that slip beyond ~1.5 m/s² on a polished
    floor) and a camera that delivers a frame every ~0.23 s.
    """

    speed_mm_s: float = doc(
        "cruise speed along a straight run, mm/s. Default: 60 % of the Robotino's top speed; "
        "a frame every ~0.23 s still sees the tape every ~140 mm", 600.0, gt=0, le=2000)
    turn_speed_deg_s: float = doc("turn rate in place, deg/s (the Robotino turns at up to "
                                  "~180 deg/s without its wheels slipping)", 180.0, gt=0,
                                  le=720)
    lookahead_mm: float = doc("pure-pursuit lookahead distance L, mm", 450.0, gt=0, le=5000)
    accel_mm_s2: float = doc("forward/lateral acceleration limit, mm/s² (default: about half "
                             "of what the omniwheels hold on a polished floor)", 800.0, gt=0)
    decel_mm_s2: float = doc("braking used for the stop profile at the end of a run, mm/s²",
                             800.0, gt=0)
    turn_accel_deg_s2: float = doc("angular acceleration limit (turns and steering), deg/s² "
                                   "(default: with the lead for the body's lag the motors "
                                   "see ~640, below the ~650 deg/s² the wheels hold)", 500.0,
                                   gt=0)
    max_omega_deg_s: float = doc("steering rate limit while following the line, deg/s",
                                 90.0, gt=0)
    min_speed_mm_s: float = doc("creep speed near the end of an edge, mm/s", 20.0, gt=0)
    stop_margin_mm: float = doc("a run is done this far before its (re-localised) end, mm",
                                1.0, ge=0, le=200)
    body_lag_s: float = doc(
        "the base's velocity response time, s: the stop profile aims where the body will "
        "be this much later, and turns lead their rate by it (the Robotino's motor "
        "controllers: ~0.1 s)", 0.1, ge=0, le=2)
    frame_delay_ms: float | Literal["auto"] = doc(
        "the exposure happens this long after a frame's stamp, ms; `auto` (default): "
        "measured on the move from the tape's image against odometry (gridbt.control."
        "frame_delay; 40 ms until the body has moved enough to tell). A snapshot driver "
        "stamps its request and the camera exposes at its next sensor frame (the lab's AXIS "
        "207W: ~40 ms); an MJPEG driver stamps the arrival (minus the latency)", "auto",
        ge=-10000, le=2000)
    approach_speed_mm_s: float = doc(
        "at most this fast within approach_mm of a stop, mm/s: the last sightings of the "
        "crossing at the stop node are taken slowly (their error grows with speed × the "
        "stamp's error)", 300.0, gt=0)
    approach_mm: float = doc("the approach zone before a stop, mm (the camera sees a crossing "
                             "from ~600 mm to ~280 mm ahead)", 380.0, ge=0)
    arrive_tolerance_mm: float = doc(
        "at rest, further than this from the stop node (by the robot's own estimate) it "
        "creeps the rest of the way, mm", 12.0, gt=0)
    rest_speed_mm_s: float = doc("odometry speed below which the body counts as at rest, "
                                 "mm/s (8 mm/s: under a mm still to go with a 0.1 s lag)",
                                 8.0, gt=0)
    rest_timeout_s: float = doc("wait at most this long for the body to come to rest, s",
                                1.0, ge=0)
    fresh_frame_s: float = doc(
        "frames up to this old do not slow the robot, s; beyond it the speed falls as "
        "cruise / (1 + (age − fresh) / frame_age_half_s)", 0.6, gt=0)
    frame_age_half_s: float = doc("frame age beyond fresh_frame_s that halves the speed, s",
                                  0.5, gt=0)
    lateral_gain_per_s: float = doc("omni base: vy = gain·offset (0 turns it off), 1/s",
                                    2.0, ge=0, le=20)
    max_vy_mm_s: float = doc("limit of the lateral correction, mm/s", 80.0, ge=0)
    gate_deg: float = doc("a line seen more than this off the followed one is not taken "
                          "(something else red in view), deg", 12.0, gt=0)
    gate_mm: float = doc("…nor one more than this beside it at the robot, mm", 60.0, gt=0)
    heading_deadband_deg: float = doc("heading error below which speed is not reduced, deg",
                                      4.0, ge=0)
    heading_half_deg: float = doc("heading error beyond the deadband that halves speed, deg",
                                  15.0, gt=0)
    offset_deadband_mm: float = doc("offset below which speed is not reduced, mm", 15.0, ge=0)
    offset_half_mm: float = doc("offset beyond the deadband that halves speed, mm", 60.0, gt=0)
    latency_compensation: bool = doc("move observations into the current pose by odometry",
                                     True)
    history_s: float = doc("length of the odometry history used for compensation, s",
                           6.0, gt=0)
    max_obs_age_s: float = doc("without a new frame for this long the robot stops and waits, "
                               "s", 6.0, gt=0)
    raw_hold_s: float = doc("without compensation, an un-refreshed line steers this long, "
                            "then the robot drives straight, s", 0.6, gt=0)
    continuation_max_deg: float = doc("tape past the end node within this angle of the line "
                                      "counts as its straight continuation, deg", 15.0, ge=0,
                                      le=45)
    end_keep_margin_mm: float = doc("tape points closer than this to the end node (or past it, "
                                    "the next edge's tape) are not used for steering, mm",
                                    40.0, ge=0)
    look_ahead_mm: float = doc("how far ahead the camera's far look-ahead row sees, mm "
                               "(the end zone starts here)", 560.0, gt=0)
    relocalise_window_mm: float = doc("a crossing is accepted within this of the expected node",
                                      150.0, ge=0)
    relocalise_from_mm: float = doc(
        "crossings seen further ahead than this do not count, mm (a calibration's range "
        "error grows with the square of the distance: +35 mm at 600 mm for 1° of pitch)",
        600.0, ge=0)
    evidence_sightings: int = doc(
        "a stop is placed by its crossing only when seen at least this often within "
        "relocalise_from_mm; at the goal, fewer ends the mission with `arrival unsure`", 2,
        ge=1, le=20)
    evidence_spread_mm: float = doc(
        "…and when that many of them agree with the placement within this (plus half "
        "evidence_slope of how much further than the nearest they were seen), mm (a sound "
        "camera: a few mm; a sagged or tilted mount or wrong frame stamps: tens)", 25.0,
        gt=0)
    evidence_slope: float = doc(
        "…and when their node estimates drift with the distance seen at by at most this, "
        "mm per mm (a sound camera: ~0.1; 40 mm lower or 8° off: 0.4 and more)", 0.3, gt=0)
    evidence_crab_deg: float = doc(
        "…and when the body went where it pointed within this over the run, by odometry, "
        "deg (a camera turned 8° on its mount: 4-5° crabwise; the bad day's slip and "
        "clutter: up to ~3.6°)", 4.0, gt=0)
    evidence_odometry_mm: float = doc(
        "…and when it agrees with dead reckoning from the run's previous node within this, "
        "mm, plus evidence_odometry_frac of the edge", 40.0, ge=0)
    evidence_odometry_frac: float = doc(
        "the part of dead reckoning's tolerance that grows with the edge (odometry's scale, "
        "slip and nodes laid off the grid)", 0.05, ge=0, le=1)
    relocalise_last: int = doc("a node is placed by this many nearest crossings (weighted by "
                               "1/distance⁴)", 4, ge=1, le=50)
    turn_tolerance_deg: float = doc(
        "a rotation is complete within this of its target by odometry, deg (the wheels "
        "read their own turn to ~1 %: finer corrections chase the odometry's error)", 3.0,
        gt=0)
    min_turn_rate_deg_s: float = doc("creep rate at the end of a rotation, deg/s", 4.0, gt=0)
    turn_to_crossing: bool = doc(
        "turn onto the direction of the crossing tape seen on the way to the node (no stop "
        "to align), when it was seen within turn_crossing_max_deg of the nominal turn", True)
    turn_crossing_max_deg: float = doc(
        "largest difference between the crossing's direction and the nominal turn that is "
        "trusted, deg (nodes laid ±25 mm off put a 1 m edge ±1.5° off; beyond that the "
        "sightings are suspect and the turn aligns at rest instead)", 5.0, gt=0, le=45)
    align_after_turn: bool = doc(
        "without a crossing seen (or trusted), stop after the turn and rotate onto the tape "
        "seen ahead; off by default: the line follower aligns on the move, without the "
        "stop", False)
    align_tolerance_deg: float = doc("tape heading accepted as aligned after a turn, deg",
                                     1.0, gt=0)
    align_max_tries: int = doc("alignment corrections after a turn", 3, ge=0, le=20)
    align_timeout_s: float = doc("give up aligning (keep the odometry turn) after, s",
                                 2.5, gt=0)
    settle_s: float = doc("after a rotation, wait at least this long for the body to stop, s",
                          0.05, ge=0)
    settle_timeout_s: float = doc("…and at most this much longer for odometry to be at rest, s",
                                  1.0, ge=0)
    rest_rate_deg_s: float = doc("odometry rate below which the body counts as at rest, deg/s",
                                 2.0, gt=0)
    odometry_fixes: int = doc("rotations to correct what odometry says was turned (beyond "
                              "turn_tolerance_deg)", 1, ge=0, le=10)


def within(cfg: ControlConfig, limits: MotionLimits | None) -> ControlConfig:
    """The control config kept within what the robot itself allows (its daemon's ramp and
    clamp): a stop profile never asks for more deceleration than the robot's ramp gives,
    and turns never ask for more than its clamp. Unchanged without limits."""
    if limits is None:
        return cfg
    return replace(
        cfg, speed_mm_s=min(cfg.speed_mm_s, limits.speed_mm_s),
        accel_mm_s2=min(cfg.accel_mm_s2, limits.accel_mm_s2),
        decel_mm_s2=min(cfg.decel_mm_s2, limits.accel_mm_s2),
        turn_accel_deg_s2=min(cfg.turn_accel_deg_s2, limits.alpha_deg_s2),
        turn_speed_deg_s=min(cfg.turn_speed_deg_s, limits.omega_deg_s),
        max_omega_deg_s=min(cfg.max_omega_deg_s, limits.omega_deg_s))
