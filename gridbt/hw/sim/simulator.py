"""The built-in simulator: a taped floor, a Robotino-like body and a late, noisy camera.

Everything runs on a virtual clock (`SimClock`): advancing it (`sleep_until`, `advance`)
steps the physics, so missions run far faster than real time and are deterministic for a
seed. The simulator implements the `Base` and `Camera` protocols; behaviours cannot tell
it from hardware. Ground truth (true pose, cross-track) is exposed for metrics only.

Camera timing: the simulated camera is asked for frame after frame. Frame k is requested
at q_k, exposed (captured) at c_k = q_k + `capture_delay_ms` and arrives at r_k = q_k +
latency_k (the lab's AXIS 207W: typically 210–250 ms, spikes ~480 ms). With
`period_ms: 0` the next request goes out when a frame has arrived (+ `gap_ms`), so the
latency sets the frame rate; with a period the requests go out on it and the frames
arrive in order, a latency later. `grab()` never blocks: it returns the newest frame
that has arrived by the virtual now, seq = frame index, stamped as a real driver would
(`stamp`: capture, request or arrival). The camera streams from before the start: frame
0 was captured at the start pose and is ready at the start time. Frames are rendered
lazily, only when grabbed, with the *true* camera (the calibration moved by the
`sim.camera` mount errors) and the robot's true velocity at the capture (motion blur,
rolling shutter); the robot's software keeps the calibration file.

Body: the set-point (refreshed within `body.watchdog_s`, else the motors stop) is followed
by the wheels with a first-order lag and acceleration/speed limits; the body follows the
wheels over the floor only within the traction limit (beyond it they slip, and odometry,
which counts wheel turns, does not see it). The body's real motion adds slowly varying
curving and slip that the wheels do not see, and odometry integrates the wheel speeds
with a scale error, per-wheel errors, slip noise and heading drift. The tape is laid
slightly wavy between the nodes (`floor.tape_wave_mm`). With `physics: mujoco` the body's
motion over the floor is MuJoCo's instead (`gridbt.hw.sim.mjphysics`: the wheels push the
body through velocity actuators clipped to the traction), the wheels and odometry as here.

The simulator takes its own config section (`SimConfig`) and plain values (grid, start
pose, camera model); the composition root (`gridbt.app.compose.make_simulator`) builds one
for a mission.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from gridbt.control.kinematics import (
    DEFAULT_GEOMETRY,
    Odometry,
    integrate_pose,
    robot_velocity,
    wheel_rpm,
)
from gridbt.errors import BaseError, ConfigError
from gridbt.hw.drivers.setpoints import checked_velocity
from gridbt.hw.interfaces import Pose, SensorFrame, Velocity
from gridbt.hw.shaping import Controld3Shaper
from gridbt.hw.sim.camera import SimCamera, true_camera
from gridbt.hw.sim.mjphysics import MujocoBody
from gridbt.hw.sim.settings import (
    BatteryConfig,
    BodyConfig,
    FaultsConfig,
    Obstacle,
    SensorsConfig,
    SimCameraConfig,
    SimConfig,
    TapeGap,
)
from gridbt.perception.camera import CameraModel, load_camera_model
from gridbt.world.grid import Grid
from gridbt.world.markers import placed

# ----- IR distance sensors: the Robotino's published voltage → distance table --------------
IR_CURVE_V = np.array([0.30, 0.39, 0.41, 0.50, 0.75, 0.80, 0.95, 1.05, 1.30, 1.40, 1.55, 1.80,
                       2.35, 2.55])
IR_CURVE_M = np.array([0.41, 0.35, 0.30, 0.25, 0.18, 0.16, 0.14, 0.12, 0.10, 0.09, 0.08, 0.07,
                       0.05, 0.04])
IR_COUNT = 9


def ir_distance_m(voltage: float | np.ndarray) -> float | np.ndarray:
    """Sensor voltage → distance (m) by the table above, linear between, clamped at its ends."""
    result: float | np.ndarray = np.interp(voltage, IR_CURVE_V, IR_CURVE_M)
    return result


def ir_voltage(distance_m: float | np.ndarray) -> float | np.ndarray:
    """Distance (m) → sensor voltage: the table inverted; beyond 0.41 m it fades as 1/d."""
    d = np.asarray(distance_m, dtype=float)
    v = np.interp(d, IR_CURVE_M[::-1], IR_CURVE_V[::-1])
    far = d > IR_CURVE_M[0]
    result: float | np.ndarray = np.where(far, IR_CURVE_V[0] * IR_CURVE_M[0] / np.maximum(d, 1e-9),
                                          v)
    return result


# ----- clock -----------------------------------------------------------------------------------
class SimClock:
    """Virtual monotonic time; advancing it steps whatever is attached (the simulator).

    With `realtime=True`, `sleep_until` also waits on the wall clock, so the simulation
    runs at the pace of real time (for watching a run).
    """

    def __init__(self, start: float = 0.0, realtime: bool = False) -> None:
        self._t = float(start)
        self.realtime = realtime
        self._wall0: float | None = None
        self._listeners: list[Any] = []

    def attach(self, callback: Any) -> None:
        """Call `callback(t)` to bring the world up to time t before the clock moves there."""
        self._listeners.append(callback)

    def now(self) -> float:
        """The virtual time, s."""
        return self._t

    def advance_to(self, t: float) -> None:
        """Move time forward to t (no-op when t is not in the future)."""
        if t <= self._t:
            return
        for cb in self._listeners:
            cb(t)
        self._t = t

    def advance(self, dt: float) -> None:
        """Move time forward by dt seconds."""
        self.advance_to(self._t + dt)

    step = advance

    def sleep_until(self, t: float) -> None:
        """Advance to t (and, in real-time mode, wait on the wall clock until then)."""
        if self.realtime:
            if self._wall0 is None:
                self._wall0 = time.monotonic() - self._t
            delay = (self._wall0 + t) - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        self.advance_to(t)


# ----- helpers ---------------------------------------------------------------------------------
def tape_segments(grid: Grid, positions: np.ndarray | None = None,
                  extend_mm: float = 9.5, wave_mm: float = 0.0,
                  rng: np.random.Generator | None = None, piece_mm: float = 250.0
                  ) -> np.ndarray:
    """(K,2,2) world segments of tape: per undirected edge, extended to close corners.

    Straight by default (one segment per edge). With `wave_mm` each edge's tape is laid
    slightly curved: its deviation from the node-to-node line is
    w(s) = wave·(c₁·sin(πs/L) + c₂·sin(2πs/L)) (a bow and an S, |c₁| + |c₂| ≤ 1 drawn from
    `rng`), zero at both nodes, as pieces of at most `piece_mm`.
    """
    xy = grid.xy if positions is None else positions
    pairs = sorted({(min(s, d), max(s, d)) for s, d in zip(grid.src.tolist(), grid.dst.tolist())})
    out: list[np.ndarray] = []
    for s, d in pairs:
        a, b = xy[s], xy[d]
        length = max(float(np.hypot(*(b - a))), 1e-9)
        u = (b - a) / length
        if wave_mm <= 0:
            out.append(np.array([[a - u * extend_mm, b + u * extend_mm]]))
            continue
        gen = rng if rng is not None else np.random.default_rng(0)
        c = gen.uniform(-1.0, 1.0, 2)
        if abs(c).sum() > 1.0:
            c /= abs(c).sum()
        n = max(2, int(math.ceil(length / piece_mm)))
        sv = np.linspace(0.0, length, n + 1)
        w = wave_mm * (c[0] * np.sin(np.pi * sv / length) + c[1] * np.sin(2 * np.pi * sv / length))
        normal = np.array([-u[1], u[0]])
        pts = a + sv[:, None] * u + w[:, None] * normal
        pts[0] -= u * extend_mm
        pts[-1] += u * extend_mm
        out.append(np.stack([pts[:-1], pts[1:]], axis=1))
    return np.concatenate(out) if out else np.zeros((0, 2, 2))


def cross_track_mm(pose: Pose | tuple[float, float], a: tuple[float, float],
                   b: tuple[float, float]) -> float:
    """Signed distance of a point from the line a→b (positive = left of it), mm."""
    px, py = (pose.x, pose.y) if isinstance(pose, Pose) else pose
    dx, dy = b[0] - a[0], b[1] - a[1]
    n = math.hypot(dx, dy)
    if n == 0:
        return math.hypot(px - a[0], py - a[1])
    return (dx * (py - a[1]) - dy * (px - a[0])) / n


@dataclass(frozen=True)
class Truth:
    """Ground truth at one instant (for metrics and plots, never for control)."""

    t: float
    pose: Pose
    velocity: Velocity
    odometry: Pose
    bumper: bool
    battery_v: float


# ----- the simulator ---------------------------------------------------------------------------
class Simulator:
    """The simulated world: body physics, sensors, battery, camera schedule, ground truth.

    Public: `clock` (SimClock), `base` (SimBase), `camera` (SimCamera), `camera_model`
    (the calibration the robot's software uses), `true_camera` (what the frames are
    rendered with), `truth` / `true_pose()` (ground truth), `odometry`,
    `node_position(name)` (true node positions), `tape` (K,2,2 world segments),
    `collided`, `distance_mm`, `settle()` (run on until at rest), `step(dt)`, `close()`.
    """

    def __init__(
        self,
        config: SimConfig | None = None,
        grid: Grid | None = None,
        start: Pose | None = None,
        camera_model: CameraModel | None = None,
        realtime: bool = False,
        extra_obstacles: list[Obstacle] | None = None,
    ) -> None:
        self.config = cfg = config or SimConfig()
        self.clock = SimClock(realtime=realtime)
        self.grid = grid
        seeds = np.random.SeedSequence(cfg.seed).spawn(7)
        self._rng_layout, self._rng_body, self._rng_cam, self._rng_ir, self._rng_bat = (
            np.random.default_rng(s) for s in seeds[:5])
        self._frame_seed = int(seeds[5].generate_state(1)[0])
        rng_tape = np.random.default_rng(seeds[6])
        nominal = Pose() if start is None else start
        if grid is not None:
            jitter = self._rng_layout.uniform(-1, 1, grid.xy.shape) * cfg.node_jitter_mm
            self.node_xy = grid.xy + jitter
            self.tape = tape_segments(grid, self.node_xy, cfg.floor.tape_width_mm / 2.0,
                                      cfg.floor.tape_wave_mm, rng_tape)
            true_xy = self._true_node_near(nominal)
        else:
            self.node_xy = np.zeros((0, 2))
            self.tape = np.zeros((0, 2, 2))
            true_xy = (nominal.x, nominal.y)
        fx, fy, fphi = cfg.start_error   # placed by hand: a little off the node and edge
        p = integrate_pose(Pose(true_xy[0], true_xy[1], nominal.phi_deg), fx, fy, 0.0)
        self._pose = Pose(p.x, p.y, nominal.phi_deg + fphi)
        self.start_pose = self._pose
        self._physics: MujocoBody | None = None
        if cfg.physics == "mujoco":
            self._physics = MujocoBody(self._pose, cfg.body.traction_mm_s2)
        self.obstacles = list(cfg.obstacles) + list(extra_obstacles or [])
        self.gaps = self._gap_segments(cfg.faults.tape_gaps)
        #: the node markers where they lie (beside the true nodes)
        self.markers = placed(grid.markers if grid is not None else None, self.node_position)
        #: the calibration (what the robot's software believes) and the true camera the
        #: frames are rendered with: two models, never one object
        self.camera_model = camera_model if camera_model is not None else load_camera_model()
        self.true_camera = true_camera(self.camera_model, cfg.camera)
        self._t = 0.0
        self._vel = np.zeros(3)        # the wheels' robot-frame velocity (mm/s, mm/s, deg/s)
        self._body = np.zeros(3)       # the body's over the floor (differs while slipping)
        self._cmd = np.zeros(3)
        self._cmd_t = -math.inf
        self._shaper = Controld3Shaper(cfg.body.speed_setting) \
            if cfg.body.robot_shaping == "robotino4" else None
        self.odometry = Odometry(pose=nominal)
        self._odo_vel = Velocity()
        self._ticks = np.zeros(3)
        self._wheel_err = self._rng_body.normal(0.0, cfg.body.wheel_scale_sigma, 3)
        self._slip = np.zeros(3)
        self._slip_next = 0.0
        self._disturb = np.zeros(3)   # curve (deg/m), side slip, turn slip: slowly varying
        self._drained_v = 0.0
        self._distance_mm = 0.0
        self.bumper = False
        self.collided = False
        self.digital_outputs = 0                              # bit n = output n on
        self.output_log: list[tuple[float, int, bool]] = []   # (t, output, on) as switched
        # an obstacle already touching the robot presses the bumper from the first reading
        self.bumper = self._contact(self._pose, 0.0) <= cfg.sensors.contact_mm
        self.clock.attach(self._advance)
        self.camera = SimCamera(self)
        self.base = SimBase(self)

    # ----- layout ------------------------------------------------------------------------
    def _true_node_near(self, nominal: Pose) -> tuple[float, float]:
        assert self.grid is not None
        d = np.hypot(*(self.grid.xy - (nominal.x, nominal.y)).T)
        i = int(np.argmin(d))
        if d[i] < 1.0:
            return float(self.node_xy[i, 0]), float(self.node_xy[i, 1])
        return nominal.x, nominal.y

    def _gap_segments(self, gaps: list[TapeGap]) -> list[np.ndarray]:
        out = []
        for gap in gaps:
            if self.grid is None or any(n not in self.grid for n in gap.edge):
                raise ConfigError("sim.faults.tape_gaps", f"edge {list(gap.edge)} is not on "
                                  "the mission's grid")
            a = self.node_xy[self.grid.index[gap.edge[0]]]
            b = self.node_xy[self.grid.index[gap.edge[1]]]
            u = (b - a) / max(np.hypot(*(b - a)), 1e-9)
            n = np.array([-u[1], u[0]]) * (self.config.floor.tape_width_mm
                                           + self.config.floor.tape_wave_mm)
            p, q = a + u * gap.from_mm, a + u * gap.to_mm
            out.append(np.array([p - n, q - n, q + n, p + n]))   # covers the wavy tape too
        return out

    def node_position(self, node: str) -> tuple[float, float]:
        """True position of a node on the floor (differs from the grid with node_jitter_mm)."""
        assert self.grid is not None
        x, y = self.node_xy[self.grid.index[node]]
        return float(x), float(y)

    def active_obstacles(self, t: float | None = None) -> list[Obstacle]:
        """Obstacles on the floor at time t (default: now)."""
        t = self._t if t is None else t
        return [o for o in self.obstacles if o.active(t)]

    # ----- physics -----------------------------------------------------------------------
    def _advance(self, t_end: float) -> None:
        step = self.config.body.substep_s
        while self._t < t_end - 1e-12:
            nxt = min(t_end, self._t + step)
            cap = self.camera.next_capture_after(self._t)
            if cap is not None and self._t < cap < nxt:
                nxt = cap
            self._integrate(nxt - self._t)
            self._t = nxt
            self.camera.on_time(self._t, self._pose)

    def _contact(self, pose: Pose, t: float) -> float:
        r = self.config.body.radius_mm
        return min((o.distance_mm(pose.x, pose.y) - r for o in self.active_obstacles(t)),
                   default=math.inf)

    def _integrate(self, dt: float) -> None:
        b = self.config.body
        if self._t - self._cmd_t > b.watchdog_s:
            target = np.zeros(3)
        else:
            target = self._cmd.copy()
        if self._shaper is not None:   # the robot's own daemon between command and motors
            self._shaper.command(target[0] / 1000.0, target[1] / 1000.0,
                                 math.radians(target[2]))
            vx, vy, w = self._shaper.advance_to(self._t + dt)
            target = np.array([vx * 1000.0, vy * 1000.0, math.degrees(w)])
        sp = math.hypot(target[0], target[1])
        if sp > b.max_speed_mm_s:
            target[:2] *= b.max_speed_mm_s / sp
        target[2] = max(-b.max_omega_deg_s, min(b.max_omega_deg_s, target[2]))
        k = 1.0 if b.tau_s == 0 else 1.0 - math.exp(-dt / b.tau_s)
        dv = (target - self._vel) * k
        lin = math.hypot(dv[0], dv[1])
        if lin > b.max_accel_mm_s2 * dt:
            dv[:2] *= b.max_accel_mm_s2 * dt / lin
        dv[2] = max(-b.max_alpha_deg_s2 * dt, min(b.max_alpha_deg_s2 * dt, dv[2]))
        vel = self._vel + dv
        mean = 0.5 * (self._vel + vel)        # the wheels' motion (what odometry sees)
        if self._physics is not None:         # the body's motion from MuJoCo's physics
            cand, real = self._physics.step(mean, dt)
            body = real
        else:
            body, real, cand = self._kinematic_body(vel, dt)
        gap = self._contact(cand, self._t + dt)
        # the body stops against an obstacle; moving away from one it touches is allowed
        if gap < 0 and gap < self._contact(self._pose, self._t + dt):
            self.collided = True
            vel = np.zeros(3)
            body = np.zeros(3)
            mean = np.zeros(3)
            real = mean
            cand = self._pose
            gap = self._contact(cand, self._t + dt)
            if self._physics is not None:
                self._physics.halt(cand)
        self.bumper = gap <= self.config.sensors.contact_mm
        self._vel = vel
        self._body = body
        self._pose = cand
        self._odometry_step(mean, dt)
        speed = math.hypot(real[0], real[1])
        self._distance_mm += speed * dt
        bat = self.config.battery
        self._drained_v += bat.idle_drain_v_per_h * dt / 3600.0
        self._drained_v += bat.motion_drain_v_per_km * speed * dt / 1e6

    def _kinematic_body(self, vel: np.ndarray, dt: float
                        ) -> tuple[np.ndarray, np.ndarray, Pose]:
        """gridbt's body model: the body follows the wheels (now at `vel`) within the
        traction limit, disturbed; its velocity at the step's end, its mean over the step
        (robot frame) and the pose it reaches."""
        b = self.config.body
        # the body follows the wheels within the traction limit; beyond it they slip
        db = vel - self._body
        lin = math.hypot(db[0], db[1])
        cap = b.traction_mm_s2 * dt
        if lin > cap:
            db[:2] *= cap / lin
        cap_w = math.degrees(b.traction_mm_s2 / DEFAULT_GEOMETRY.base_radius_mm) * dt
        db[2] = max(-cap_w, min(cap_w, db[2]))
        body = self._body + db
        real = self._disturbed(0.5 * (self._body + body), dt)   # the body's over the floor
        cand = integrate_pose(self._pose, float(real[0] * dt), float(real[1] * dt),
                              float(real[2] * dt))
        return body, real, cand

    def _disturbed(self, mean: np.ndarray, dt: float) -> np.ndarray:
        """The body's real motion: the wheels' motion plus slowly varying curving and slip."""
        b = self.config.body
        speed = math.hypot(mean[0], mean[1])
        moved = (speed + abs(math.radians(mean[2])) * DEFAULT_GEOMETRY.base_radius_mm) * dt
        if moved > 0:
            # Ornstein-Uhlenbeck in distance: correlation length disturbance_length_mm
            a = math.exp(-moved / b.disturbance_length_mm)
            sig = np.array([b.curve_noise_deg_per_m, b.side_slip, b.turn_slip])
            self._disturb = a * self._disturb + math.sqrt(1 - a * a) * sig * \
                self._rng_body.normal(0.0, 1.0, 3)
        out = mean.copy()
        out[1] += self._disturb[1] * mean[0]
        out[2] = mean[2] * (1.0 + self._disturb[2]) + self._disturb[0] * speed / 1000.0
        return out

    def _odometry_step(self, mean: np.ndarray, dt: float) -> None:
        b = self.config.body
        stop = self.config.faults.encoders_stop_s
        if stop is not None and self._t >= stop:   # the encoders count no more
            self._odo_vel = Velocity()
            return
        if self._t >= self._slip_next:
            self._slip = self._rng_body.normal(0.0, b.slip_sigma, 3)
            self._slip_next = self._t + b.slip_period_s
        rpm = np.array(wheel_rpm(float(mean[0]), float(mean[1]), float(mean[2])))
        measured = rpm * (1.0 + b.odo_scale_error + self._wheel_err + self._slip)
        self._ticks += measured / 60.0 * dt * DEFAULT_GEOMETRY.ticks_per_rev
        vx, vy, w = robot_velocity(*measured)
        w += b.heading_drift_deg_per_m * math.hypot(vx, vy) / 1000.0
        self._odo_vel = Velocity(vx, vy, w)
        self.odometry.update_velocity(vx, vy, w, dt)

    # ----- sensors -----------------------------------------------------------------------
    def battery_v(self) -> float:
        """The battery voltage now (with reading noise)."""
        bat = self.config.battery
        v = bat.full_v - self._drained_v
        if bat.drop_at_s is not None and self._t >= bat.drop_at_s:
            v = min(v, bat.drop_to_v)
        return float(v + self._rng_bat.normal(0.0, bat.noise_v)) if bat.noise_v else float(v)

    def ir_voltages(self) -> np.ndarray:
        """The 9 IR sensor voltages now (sensor n at 40°·n from forward), with noise."""
        s = self.config.sensors
        obstacles = self.active_obstacles()
        dist = np.full(IR_COUNT, math.inf)
        for n in range(IR_COUNT):
            a = math.radians(self._pose.phi_deg + 40.0 * n)
            dx, dy = math.cos(a), math.sin(a)
            ox = self._pose.x + s.ir_mount_radius_mm * dx
            oy = self._pose.y + s.ir_mount_radius_mm * dy
            dist[n] = min((o.ray_mm(ox, oy, dx, dy) for o in obstacles), default=math.inf)
        v = ir_voltage(np.minimum(dist, 1e6) / 1000.0)
        if s.ir_noise_v:
            v = v + self._rng_ir.normal(0.0, s.ir_noise_v, IR_COUNT)
        return np.clip(v, 0.0, 2.55)

    def read(self) -> SensorFrame:
        """One SensorFrame at the current virtual time."""
        volts = self.ir_voltages()
        return SensorFrame(
            stamp=self._t,
            odometry=self.odometry.pose,
            velocity=self._odo_vel,
            bumper=self.bumper,
            distances_m=tuple(float(d) for d in np.asarray(ir_distance_m(volts))),
            battery_v=self.battery_v(),
            extra={"ticks": tuple(int(round(v)) for v in self._ticks),
                   "ir_voltage": tuple(float(v) for v in volts)},
        )

    def command(self, vx: float, vy: float, omega: float) -> None:
        """Set the velocity set-point (robot frame, mm/s and deg/s)."""
        values = (vx, vy, omega)
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
            raise BaseError(f"sim base: velocity set-point must be finite numbers, got {values}")
        self._cmd = np.array(values, dtype=float)
        self._cmd_t = self._t

    @property
    def commanded(self) -> Velocity:
        """The last velocity set-point the base received (mm/s, deg/s)."""
        return Velocity(float(self._cmd[0]), float(self._cmd[1]), float(self._cmd[2]))

    # ----- ground truth ------------------------------------------------------------------
    def true_pose(self) -> Pose:
        """The robot's true pose (world mm, deg)."""
        return self._pose

    @property
    def truth(self) -> Truth:
        """Ground truth now."""
        v = self._body
        return Truth(self._t, self._pose, Velocity(float(v[0]), float(v[1]), float(v[2])),
                     self.odometry.pose, self.bumper, self.config.battery.full_v - self._drained_v)

    @property
    def at_rest(self) -> bool:
        """The body and the wheels have stopped (below 0.5 mm/s and 0.2 deg/s)."""
        return all(math.hypot(v[0], v[1]) < 0.5 and abs(v[2]) < 0.2
                   for v in (self._body, self._vel))

    def settle(self, timeout_s: float = 5.0, step_s: float = 0.05) -> Pose:
        """Let time run (on the set-point given, normally zero) until the robot is at rest,
        at most `timeout_s`; the true pose then. For ground truth at the end of a run."""
        end = self._t + timeout_s
        while not self.at_rest and self.clock.now() < end - 1e-9:
            self.clock.advance(min(step_s, end - self.clock.now()))
        return self._pose

    @property
    def distance_mm(self) -> float:
        """Distance the body has really driven, mm."""
        return self._distance_mm

    def step(self, dt: float) -> None:
        """Advance the simulation (and its clock) by dt seconds."""
        self.clock.advance(dt)

    def close(self) -> None:
        """Stop the base; nothing else to release."""
        self.base.stop()


class SimBase:
    """The `Base` protocol on the simulator."""

    def __init__(self, sim: Simulator) -> None:
        self._sim = sim
        self.closed = False

    def read(self) -> SensorFrame:
        """Sensors now (stamp = virtual time)."""
        return self._sim.read()

    def set_velocity(self, vx: float, vy: float, omega: float) -> None:
        """Velocity set-point; like the real firmware it lapses after `body.watchdog_s`."""
        if self.closed:
            raise BaseError("sim base: set_velocity after close")
        self._sim.command(*checked_velocity("sim base", vx, vy, omega))

    def stop(self) -> None:
        """Zero velocity now."""
        self._sim.command(0.0, 0.0, 0.0)

    def set_output(self, n: int, on: bool) -> None:
        """Switch digital output n (0-7): logged in `Simulator.output_log` as (t, n, on)."""
        if not 0 <= n <= 7:
            raise BaseError(f"sim base: digital output {n} is not 0-7")
        sim = self._sim
        sim.digital_outputs = (sim.digital_outputs | (1 << n)) if on \
            else (sim.digital_outputs & ~(1 << n))
        sim.output_log.append((round(sim.clock.now(), 4), n, bool(on)))

    def close(self) -> None:
        """Stop and refuse further set-points."""
        self._sim.command(0.0, 0.0, 0.0)
        self.closed = True


__all__ = [
    "BatteryConfig", "BodyConfig", "FaultsConfig", "Obstacle", "SensorsConfig", "SimBase",
    "SimCamera", "SimCameraConfig", "SimClock", "SimConfig", "Simulator", "TapeGap", "Truth",
    "cross_track_mm", "ir_distance_m", "ir_voltage", "tape_segments", "true_camera",
]
