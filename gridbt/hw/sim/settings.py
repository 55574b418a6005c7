"""Mission section `sim:` and the obstacles: every parameter of the built-in simulator.

Plain dataclasses (no numpy, no OpenCV) so that loading a mission does not load the
simulator or the renderer; `gridbt.hw.sim.simulator` and `gridbt.hw.sim.render` use them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from gridbt.config.schema import doc
from gridbt.errors import ConfigError


@dataclass(frozen=True)
class Shadow:
    """A soft dark patch on the floor (a table, a person, a cart): round, fixed or moving.

    Its centre is at `center_mm + velocity_mm_s · t` on the simulation clock; inside
    `radius_mm` the light falls to `1 − depth`, over a soft edge `softness_mm` wide.
    """

    center_mm: tuple[float, float] = doc("centre at t = 0, world mm")
    radius_mm: float = doc("radius of the full shadow, mm", 300.0, gt=0)
    depth: float = doc("fraction of the light it takes away", 0.4, ge=0, le=1)
    softness_mm: float = doc("width of the soft edge (penumbra), mm", 200.0, ge=0)
    velocity_mm_s: tuple[float, float] = doc("how it moves (0, 0 = fixed), world mm/s",
                                             (0.0, 0.0))


@dataclass(frozen=True)
class Clutter:
    """Something red on the floor that is not the tape.

    `tile`: the floor tile that contains `at_mm` is reddish (a repaired tile); `box`: a
    flat red footprint `size_mm` (along, across) centred at `at_mm`, turned `angle_deg`
    (a toolbox, a red mat); `cable`: a red cable `width_mm` wide along `points_mm`.
    """

    kind: Literal["tile", "box", "cable"] = doc("tile, box or cable")
    at_mm: tuple[float, float] | None = doc("a point in the tile, or the box's centre, world mm",
                                            None)
    size_mm: tuple[float, float] = doc("box length and width, mm", (300.0, 200.0))
    angle_deg: float = doc("box direction (its length) from world x, deg", 0.0)
    points_mm: tuple[tuple[float, float], ...] = doc("cable: its course, world mm", ())
    width_mm: float = doc("cable width, mm", 8.0, gt=0)
    bgr: tuple[float, float, float] | None = doc(
        "colour, BGR (null: terracotta for a tile, signal red for a box or cable)", None)

    def __post_init__(self) -> None:
        if self.kind in ("tile", "box") and self.at_mm is None:
            raise ConfigError("at_mm", f"a {self.kind} needs at_mm: [x, y]")
        if self.kind == "box" and min(self.size_mm) <= 0:
            raise ConfigError("size_mm", "a box needs positive size_mm: [length, width]")
        if self.kind == "cable" and len(self.points_mm) < 2:
            raise ConfigError("points_mm", "a cable needs at least two points")

    @property
    def colour(self) -> tuple[float, float, float]:
        """Its BGR colour (the default for its kind when `bgr` is not given)."""
        if self.bgr is not None:
            return self.bgr
        return (80.0, 100.0, 185.0) if self.kind == "tile" else (45.0, 45.0, 205.0)


@dataclass(frozen=True)
class FloorSpec:
    """The look of the floor, the tape and the room (colours are BGR 0-255)."""

    tile_mm: float = doc("floor tile size, mm", 400.0, gt=0)
    grout_mm: float = doc("grout line width between tiles, mm", 2.5, ge=0)
    tile_bgr: tuple[float, float, float] = doc("tile colour, BGR", (196.0, 200.0, 202.0))
    tile_tone: float = doc("per-tile brightness variation (fraction)", 0.05, ge=0, le=1)
    grout_bgr: tuple[float, float, float] = doc("grout colour, BGR", (150.0, 152.0, 155.0))
    speckle_mm: float = doc("terrazzo chip cell size, mm", 3.0, gt=0)
    speckle_dark: float = doc("fraction of cells with a black chip", 0.07, ge=0, le=1)
    speckle_grey: float = doc("fraction of cells with a grey chip", 0.15, ge=0, le=1)
    dark_bgr: tuple[float, float, float] = doc("black chip colour, BGR", (48.0, 48.0, 52.0))
    grey_bgr: tuple[float, float, float] = doc("grey chip colour, BGR", (128.0, 130.0, 134.0))
    tape_width_mm: float = doc("tape width, mm", 19.0, gt=0)
    tape_bgr: tuple[float, float, float] = doc("tape colour, BGR", (40.0, 40.0, 200.0))
    tape_edge_mm: float = doc("softness of the tape edge on the floor, mm", 0.5, ge=0)
    gloss: float = doc("strength of the mirrored ceiling lamps (0 = matte)", 0.30, ge=0)
    ceiling_mm: float = doc("lamp height above the floor, mm", 2800.0, gt=0)
    lamp_spacing_mm: tuple[float, float] = doc("lamp pitch along x and y, mm",
                                               (2400.0, 1800.0))
    lamp_size_mm: tuple[float, float] = doc("lamp size along x and y, mm", (1200.0, 300.0))
    lamp_blur_mm: float = doc("blur of the lamps' reflection (glossy, not a mirror), mm",
                              250.0, ge=0)
    wall_bgr: tuple[float, float, float] = doc("colour beyond the floor, BGR",
                                               (120.0, 128.0, 132.0))
    obstacle_bgr: tuple[float, float, float] = doc("colour of an obstacle's footprint, BGR",
                                                   (70.0, 60.0, 40.0))
    max_range_mm: float = doc("floor further away than this renders as wall, mm", 8000.0,
                              gt=0)
    seed: int = doc("the floor's pattern (same seed = same floor)", 0, ge=0, le=2**32 - 1)
    light_gradient_per_m: tuple[float, float] = doc(
        "change of the light per metre along world x and y, fraction (from the world "
        "origin; clamped to 0.2-3). Default: a lab lit by windows along one side and a lamp "
        "row, about 4 % brighter per metre toward the windows", (0.04, 0.0))
    shadows: tuple[Shadow, ...] = doc("soft dark patches, fixed or moving (default: none)", ())
    red_clutter: tuple[Clutter, ...] = doc(
        "red things on the floor that are not the tape (default: none, it depends on the "
        "room)", ())
    tape_fade: float = doc(
        "how much of the tape's colour is lost toward the floor's, in patches of 30 mm from "
        "half to one and a half times this (0 = new tape, 1 = gone). Default: tape a few "
        "weeks down, scuffed by wheels and shoes", 0.1, ge=0, le=1)
    tape_wave_mm: float = doc(
        "the tape is laid slightly curved between nodes: largest deviation from the straight "
        "node-to-node line, mm (one bow and one S per edge, drawn per seed). Default: tape "
        "laid by hand along a chalk line, a few mm off", 3.0, ge=0, le=50)



# ----- configuration ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Obstacle:
    """A box (axis-aligned, size_mm = (x, y)) or a cylinder (radius_mm) on the floor.

    It exists from `appear_s` until `leave_s` (None = stays) on the simulation clock.
    """

    shape: Literal["box", "cylinder"] = doc("box or cylinder")
    center_mm: tuple[float, float] = doc("centre, world mm")
    size_mm: tuple[float, float] | None = doc("box extent along x and y, mm", None)
    radius_mm: float | None = doc("cylinder radius, mm", None, gt=0)
    appear_s: float = doc("time it appears, s", 0.0, ge=0)
    leave_s: float | None = doc("time it goes away, s (null = never)", None)

    def __post_init__(self) -> None:
        if self.shape == "box" and (self.size_mm is None or min(self.size_mm) <= 0):
            raise ConfigError("size_mm", "a box needs size_mm: [x, y] with positive values")
        if self.shape == "cylinder" and self.radius_mm is None:
            raise ConfigError("radius_mm", "a cylinder needs radius_mm")
        if self.leave_s is not None and self.leave_s <= self.appear_s:
            raise ConfigError("leave_s", f"must be after appear_s ({self.appear_s:g})")

    def active(self, t: float) -> bool:
        """Is it on the floor at time t?"""
        return self.appear_s <= t and (self.leave_s is None or t < self.leave_s)

    def distance_mm(self, x: float, y: float) -> float:
        """Distance from a point to the obstacle's outline (negative inside)."""
        cx, cy = self.center_mm
        if self.shape == "cylinder":
            assert self.radius_mm is not None
            return math.hypot(x - cx, y - cy) - self.radius_mm
        assert self.size_mm is not None
        hx, hy = self.size_mm[0] / 2.0, self.size_mm[1] / 2.0
        qx, qy = abs(x - cx) - hx, abs(y - cy) - hy
        outside = math.hypot(max(qx, 0.0), max(qy, 0.0))
        return outside + min(max(qx, qy), 0.0)

    def ray_mm(self, ox: float, oy: float, dx: float, dy: float) -> float:
        """Distance along the unit ray (ox, oy) + t·(dx, dy) to the outline (inf = no hit)."""
        cx, cy = self.center_mm
        if self.shape == "cylinder":
            assert self.radius_mm is not None
            px, py = ox - cx, oy - cy
            b = px * dx + py * dy
            c = px * px + py * py - self.radius_mm ** 2
            disc = b * b - c
            if disc < 0:
                return math.inf
            t = -b - math.sqrt(disc)
            if t < 0:
                t = -b + math.sqrt(disc)
                return 0.0 if t >= 0 else math.inf
            return t
        assert self.size_mm is not None
        lo = (cx - self.size_mm[0] / 2.0, cy - self.size_mm[1] / 2.0)
        hi = (cx + self.size_mm[0] / 2.0, cy + self.size_mm[1] / 2.0)
        tmin, tmax = -math.inf, math.inf
        for o, d, a, b in ((ox, dx, lo[0], hi[0]), (oy, dy, lo[1], hi[1])):
            if abs(d) < 1e-12:
                if o < a or o > b:
                    return math.inf
                continue
            t1, t2 = (a - o) / d, (b - o) / d
            tmin, tmax = max(tmin, min(t1, t2)), min(tmax, max(t1, t2))
        if tmax < max(tmin, 0.0):
            return math.inf
        return max(tmin, 0.0)


@dataclass(frozen=True)
class TapeGap:
    """A stretch of an edge's tape that is missing (worn, lifted): from_mm..to_mm from `edge[0]`."""

    edge: tuple[str, str] = doc("the edge, as two node names")
    from_mm: float = doc("start of the gap, mm from the first node", ge=0)
    to_mm: float = doc("end of the gap, mm from the first node", gt=0)

    def __post_init__(self) -> None:
        if self.to_mm <= self.from_mm:
            raise ConfigError("to_mm", f"must be greater than from_mm ({self.from_mm:g})")


@dataclass(frozen=True)
class BodyConfig:
    """The simulated base: velocity response, limits and odometry errors."""

    tau_s: float = doc("velocity response time constant, s", 0.10, ge=0, le=5)
    max_speed_mm_s: float = doc("translational speed limit, mm/s", 1000.0, gt=0)
    max_omega_deg_s: float = doc("rotation rate limit, deg/s", 180.0, gt=0)
    max_accel_mm_s2: float = doc("translational acceleration limit, mm/s²", 2000.0, gt=0)
    max_alpha_deg_s2: float = doc("angular acceleration limit, deg/s²", 720.0, gt=0)
    traction_mm_s2: float = doc(
        "traction limit: the body's acceleration over the floor, mm/s²; beyond it the "
        "wheels slip (they, and so odometry, follow the motors; the body lags). Default: "
        "a 20 kg Robotino on three omniwheels' rubber rollers on polished terrazzo holds "
        "about 0.15 g", 1500.0, gt=0)
    radius_mm: float = doc("body radius for contact (Ø370 mm), mm", 185.0, gt=0)
    watchdog_s: float = doc("motors stop when set-points are older than this, s", 0.5, gt=0)
    odo_scale_error: float = doc("odometry reads distances this fraction too long", 0.01,
                                 ge=-0.5, le=0.5)
    wheel_scale_sigma: float = doc("per-wheel random scale error (drawn once per run)", 0.003,
                                   ge=0, le=0.2)
    slip_sigma: float = doc("random wheel slip, fraction of wheel speed", 0.01, ge=0, le=0.5)
    slip_period_s: float = doc("slip is redrawn every this long, s", 0.2, ge=0.001)
    heading_drift_deg_per_m: float = doc("odometry heading drift per metre driven, deg", 0.3)
    curve_noise_deg_per_m: float = doc("true path: random curving while driving (std), deg/m",
                                       3.0, ge=0)
    side_slip: float = doc("true path: random sideways slip, fraction of speed (std)", 0.01,
                           ge=0, le=0.5)
    turn_slip: float = doc("true path: rotation differs from the wheels' by this (std)", 0.01,
                           ge=0, le=0.5)
    disturbance_length_mm: float = doc("distance over which the path disturbances change, mm",
                                       400.0, gt=0)
    substep_s: float = doc("physics step, s", 0.01, ge=0.0005, le=0.05)
    robot_shaping: Literal["none", "robotino4"] = doc(
        "what the robot does to a command before its motors: none (the old Robotino's I/O "
        "board), or robotino4 (REC's controld3 on a Robotino 3/4: scaled by the speed "
        "setting, clamped to 0.8 m/s and 180 deg/s, ramped at 0.4 m/s² and 180 deg/s²)",
        "none")
    speed_setting: Literal["normal", "medium", "slow", "snake"] = doc(
        "with robot_shaping robotino4: the robot's speed setting (scales every command by "
        "1, 0.75, 0.5, 0.25)", "normal")


@dataclass(frozen=True)
class SimCameraConfig:
    """The simulated camera: its true mount, timing and image disturbances (the lab's AXIS
    207W at 160x120 took 210–250 ms per snapshot, with spikes to ~480 ms).

    The camera renders with the *true* camera: the calibration file moved by the errors
    below; gridbt's vision keeps the calibration file, as on the robot. Defaults are a
    plausible lab day.
    """

    pitch_error_deg: float = doc(
        "the true camera looks this much further down than calibrated, deg. Default: a "
        "board fit leaves ~0.5° and the mount bends a little more when bumped", 1.0,
        ge=-15, le=15)
    yaw_error_deg: float = doc("the true camera looks this much further left, deg. Default: "
                               "the board squared to the robot by eye", 0.3, ge=-15, le=15)
    roll_error_deg: float = doc("the true camera is turned this much about its optical axis "
                                "(clockwise as seen from behind it), deg", 0.2, ge=-15, le=15)
    height_error_mm: float = doc("the true camera sits this much higher, mm (default: the "
                                 "height measured to a few mm)", 2.0, ge=-100, le=100)
    offset_error_mm: tuple[float, float] = doc(
        "the true camera sits this much further forward and left, mm", (2.0, -1.0))
    focal_error: float = doc("the true focal length is this fraction longer (default: a "
                             "fit from a handful of board views)", 0.01, ge=-0.3, le=0.3)
    stamp: Literal["capture", "request", "arrival"] = doc(
        "what a frame's stamp means: capture (exact, no real driver knows it), request "
        "(a snapshot camera: the time the request went out, as the AXIS and REST drivers "
        "stamp it) or arrival (a stream: the time the frame came in, as the MJPEG driver "
        "stamps it). Default: request, the lab's snapshot driver", "request")
    capture_delay_ms: float = doc(
        "from the request (or the start of a frame period) to the middle of the exposure, "
        "ms; the rest of the latency is compression and transfer. Default: the camera waits "
        "for its next sensor frame (≤ 33 ms at 30 fps) and exposes", 40.0, ge=0, le=2000)
    period_ms: float = doc(
        "time between frame starts, ms (0 = a snapshot camera asked again as soon as a "
        "frame arrives, so the latency sets the frame rate; > 0 = frames start on this "
        "period and arrive a latency later, in order, like a stream)", 0.0, ge=0, le=10000)
    latency_ms: float = doc("typical request-to-arrival latency, ms", 230.0, ge=0, le=10000)
    jitter_ms: float = doc("latency varies uniformly by ± this, ms", 20.0, ge=0)
    spike_prob: float = doc("probability of a latency spike per frame", 0.03, ge=0, le=1)
    spike_ms: float = doc("latency of a spike, ms", 480.0, ge=0)
    gap_ms: float = doc("pause between a frame's arrival and the next request (period 0), ms",
                        0.0, ge=0)
    drop_prob: float = doc("probability that a frame never arrives", 0.0, ge=0, lt=1)
    noise_std: float = doc("pixel noise, grey levels (std)", 3.0, ge=0)
    blur_px: float = doc("Gaussian blur, px", 0.0, ge=0)
    brightness: float = doc("overall brightness factor", 1.0, gt=0)
    brightness_jitter: float = doc("frame-to-frame brightness variation (std, fraction)", 0.03,
                                   ge=0, le=1)
    white_balance_jitter: float = doc(
        "frame-to-frame gain on the red and the blue channel (std, fraction, each drawn per "
        "frame). Default: the camera's automatic white balance hunts a little under "
        "fluorescent light", 0.03, ge=0, le=0.5)
    image_gradient: tuple[float, float] = doc(
        "brightness across the image: right edge minus left edge and bottom minus top, "
        "fraction of the mean. Default: lens fall-off and the lamps behind the robot",
        (0.06, -0.08))
    exposure_ms: float = doc(
        "exposure time, ms: the image is smeared along the motion by speed × exposure. "
        "Default: automatic exposure indoors, about 1/50 s", 20.0, ge=0, le=500)
    rolling_shutter_ms: float = doc(
        "time from the top row's exposure to the bottom row's, ms (0 = global shutter): a "
        "moving or turning robot sees a skewed floor. Default: a CMOS sensor read out in "
        "about a frame time", 30.0, ge=0, le=500)
    glare_prob: float = doc("probability of a glare spot in a frame", 0.0, ge=0, le=1)
    jpeg_quality: int | None = doc("pass frames through JPEG at this quality (null = raw)", None,
                                   ge=1, le=100)
    show_obstacles: bool = doc("cylinders appear in the image as dark footprints", True)


@dataclass(frozen=True)
class BatteryConfig:
    """Two 12 V lead batteries: voltage draining with use."""

    full_v: float = doc("voltage at the start, V", 24.5, gt=0)
    idle_drain_v_per_h: float = doc("drain while standing, V/h", 0.3, ge=0)
    motion_drain_v_per_km: float = doc("extra drain per km driven, V", 1.0, ge=0)
    noise_v: float = doc("reading noise (std), V", 0.02, ge=0)
    drop_at_s: float | None = doc("scheduled drop at this time, s (null = none)", None, ge=0)
    drop_to_v: float = doc("voltage after the scheduled drop, V", 17.5, ge=0)


@dataclass(frozen=True)
class SensorsConfig:
    """Bumper and IR distance sensors."""

    ir_noise_v: float = doc("IR voltage noise (std), V", 0.01, ge=0)
    ir_mount_radius_mm: float = doc("IR sensors sit this far from the centre, mm", 185.0, ge=0)
    contact_mm: float = doc("the bumper closes within this of an obstacle, mm", 1.0, ge=0)


@dataclass(frozen=True)
class FaultsConfig:
    """Scheduled trouble for tests and demos (times on the simulation clock, s)."""

    camera_covered: list[tuple[float, float]] = doc("windows [from_s, to_s] with the lens "
                                                   "covered", [])
    camera_dim: list[tuple[float, float, float]] = doc("windows [from_s, to_s, factor] of "
                                                      "changed brightness", [])
    camera_glare: list[tuple[float, float]] = doc("windows [from_s, to_s] with glare spots", [])
    tape_gaps: list[TapeGap] = doc("missing stretches of tape", [])
    encoders_stop_s: float | None = doc("from this time on the wheel encoders stop counting "
                                        "(a cable pulled): odometry stands still, s", None,
                                        ge=0)


@dataclass(frozen=True)
class SimConfig:
    """Mission section `sim:`: every simulator parameter (`--set sim.camera.latency_ms=400`)."""

    seed: int = doc("random seed: same seed, same run", 1, ge=0, le=2**32 - 1)
    renderer: Literal["gridbt", "mujoco"] = doc(
        "what renders the camera frames: gridbt's own floor renderer, or MuJoCo (an "
        "independent renderer; `pip install 'gridbt[mujoco]'`, headless EGL or OSMesa) from "
        "a scene built from the grid file", "gridbt")
    physics: Literal["gridbt", "mujoco"] = doc(
        "what moves the body: gridbt's kinematic model (the wheels' motion, the traction "
        "limit, slowly varying curving and side slip), or MuJoCo's physics (`pip install "
        "'gridbt[mujoco]'`: an 11 kg disc pushed by three omni wheels, velocity actuators "
        "at their contact points clipped to the traction; the floor's curving and side "
        "slip are not added)", "gridbt")
    body: BodyConfig = field(default_factory=BodyConfig, metadata={"doc": "the base"})
    camera: SimCameraConfig = field(default_factory=SimCameraConfig,
                                    metadata={"doc": "the camera"})
    battery: BatteryConfig = field(default_factory=BatteryConfig,
                                   metadata={"doc": "the battery"})
    sensors: SensorsConfig = field(default_factory=SensorsConfig,
                                   metadata={"doc": "bumper and IR sensors"})
    faults: FaultsConfig = field(default_factory=FaultsConfig,
                                 metadata={"doc": "scheduled faults"})
    obstacles: list[Obstacle] = doc("obstacles on the floor", [])
    node_jitter_mm: float = doc("true node positions differ from the grid by up to this, mm",
                                15.0, ge=0, le=200)
    start_error: tuple[float, float, float] = doc(
        "true start pose minus nominal: forward mm, left mm, heading deg", (0.0, 0.0, 0.0))
    floor: FloorSpec = field(default_factory=FloorSpec,
                             metadata={"doc": "look of the floor, tape and lamps "
                                                    "(gridbt.hw.sim.render)"})
    operator_script: list[tuple[float, Literal["pause", "resume", "quit"]]] = doc(
        "operator commands at mission times, [[t_s, pause|resume|quit], …] (tests, demos)", [])

    def __post_init__(self) -> None:
        for i, (t, _) in enumerate(self.operator_script):
            if not (math.isfinite(t) and t >= 0):
                raise ConfigError(f"operator_script[{i}][0]", f"must be at least 0 (got {t:g})")
