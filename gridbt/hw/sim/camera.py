"""The simulator's camera: late, noisy frames on a schedule, rendered lazily when grabbed.

Split out of `simulator.py` (its own job): the schedule of requests, captures and
arrivals, the stamp a real driver would put on a frame, and the rendering of a frame from
the pose taken at its capture with the *true* camera (`true_camera`). The timing rules
are described in `gridbt.hw.sim.simulator`'s module doc.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from gridbt.hw.interfaces import Frame, Pose
from gridbt.hw.sim.settings import SimCameraConfig
from gridbt.perception.camera import CameraModel

#: the simulator the camera belongs to (`gridbt.hw.sim.simulator.Simulator`; not imported:
#: it imports this module)
Simulator = Any


@functools.lru_cache(maxsize=16)
def _moved_camera(calibration: CameraModel, pitch: float, yaw: float, roll: float,
                  shift: tuple[float, float, float], focal: float) -> CameraModel:
    return calibration.moved(pitch, yaw, roll, shift, focal)


def true_camera(calibration: CameraModel, config: SimCameraConfig) -> CameraModel:
    """The camera the simulator renders with: the calibration moved by the `sim.camera`
    mount errors. Always a model of its own (cached per calibration and errors), so the
    renderer never shares an object, or its caches, with the detector's calibration."""
    c = config
    return _moved_camera(calibration, c.pitch_error_deg, c.yaw_error_deg, c.roll_error_deg,
                         (c.offset_error_mm[0], c.offset_error_mm[1], c.height_error_mm),
                         1.0 + c.focal_error)


@dataclass
class _Shot:
    """One scheduled camera frame: requested, exposed (captured) and arrived."""

    k: int
    request_t: float
    capture_t: float
    ready_t: float
    dropped: bool
    pose: Pose | None = None
    motion: tuple[float, float, float] = (0.0, 0.0, 0.0)   # true velocity at the capture


class SimCamera:
    """The `Camera` protocol on the simulator: late frames, never blocking (module doc)."""

    def __init__(self, sim: Simulator) -> None:
        self._sim = sim
        self._cfg = sim.config.camera
        self._shots: list[_Shot] = []
        self._next_capture = 0          # index of the first shot whose pose is not taken
        self._cache: tuple[int, Frame] | None = None
        self.rendered = 0
        self.closed = False
        first = self._latency()
        delay = min(self._cfg.capture_delay_ms / 1000.0, first)
        self._shots.append(_Shot(0, -first, -first + delay, 0.0, False, sim.start_pose))
        self._next_capture = 1
        self._extend()

    def _latency(self) -> float:
        c = self._cfg
        rng = self._sim._rng_cam
        spike = rng.random() < c.spike_prob
        base = c.spike_ms if spike else c.latency_ms
        return max(0.0, base + rng.uniform(-c.jitter_ms, c.jitter_ms)) / 1000.0

    def _extend(self) -> None:
        c = self._cfg
        last = self._shots[-1]
        if c.period_ms > 0:   # frames start on a period and arrive in order
            req = last.request_t + c.period_ms / 1000.0
        else:                 # a snapshot asked for as soon as the last one arrived
            req = last.ready_t + c.gap_ms / 1000.0
        lat = max(self._latency(), 1e-3)
        cap = max(req + min(c.capture_delay_ms / 1000.0, lat), last.capture_t + 1e-6)
        ready = max(req + lat, cap, last.ready_t + 1e-3)
        dropped = bool(self._sim._rng_cam.random() < c.drop_prob)
        self._shots.append(_Shot(last.k + 1, req, cap, ready, dropped))

    def stamp(self, shot: _Shot) -> float:
        """The stamp a real driver would put on this frame (`sim.camera.stamp`)."""
        kind = self._cfg.stamp
        if kind == "request":
            return shot.request_t
        return shot.ready_t if kind == "arrival" else shot.capture_t

    def next_capture_after(self, t: float) -> float | None:
        """The next capture time the physics must stop at (to take the pose there)."""
        if self._next_capture >= len(self._shots):
            self._extend()
        return self._shots[self._next_capture].capture_t

    def on_time(self, t: float, pose: Pose) -> None:
        """Physics reached t: take the pose (and velocity) for captures at or before t."""
        while True:
            if self._next_capture >= len(self._shots):
                self._extend()
            shot = self._shots[self._next_capture]
            if shot.capture_t > t + 1e-12:
                break
            shot.pose = pose
            v = self._sim.truth.velocity
            shot.motion = (v.vx, v.vy, v.omega)
            self._next_capture += 1
        while len(self._shots) > 64 and self._shots[1].ready_t < t - 5.0:
            self._shots.pop(0)
            self._next_capture -= 1

    def schedule(self) -> list[tuple[int, float, float, bool]]:
        """(seq, request_t, ready_t, dropped) of the frames known so far (for tests):
        ready − request is the latency the lab measured."""
        return [(s.k, s.request_t, s.ready_t, s.dropped) for s in self._shots]

    def shots(self) -> list[_Shot]:
        """The frames known so far, with their request, capture and arrival times."""
        return list(self._shots)

    def _newest(self, now: float) -> _Shot:
        best = None
        for shot in self._shots:
            if shot.ready_t <= now + 1e-12 and not shot.dropped and shot.pose is not None:
                best = shot
            elif shot.request_t > now:
                break
        if best is None:  # only old, dropped shots are known: fall back to the oldest kept
            best = self._shots[0]
        return best

    def grab(self) -> Frame:
        """The newest frame that has arrived by now (stamped as `sim.camera.stamp` says)."""
        from gridbt.errors import CameraError

        if self.closed:
            raise CameraError("sim camera: grab after close")
        shot = self._newest(self._sim.clock.now())
        if self._cache is not None and self._cache[0] == shot.k:
            return self._cache[1]
        frame = Frame(self._render(shot), self.stamp(shot), shot.k)
        self._cache = (shot.k, frame)
        return frame

    def _render(self, shot: _Shot) -> np.ndarray:
        assert shot.pose is not None
        self.rendered += 1
        return self.render_at(shot.capture_t, shot.pose, shot.k, shot.motion)

    def render_at(self, t: float, pose: Pose, k: int,
                  motion: tuple[float, float, float] | None = None) -> np.ndarray:
        """Frame number k seen from `pose` at time t (moving at `motion`: vx, vy mm/s, ω
        deg/s, robot frame), with the noise, light and faults of that time."""
        from gridbt.hw.sim.render import render_view

        sim, c = self._sim, self._cfg
        faults = sim.config.faults
        rng = np.random.default_rng([sim._frame_seed, k])
        bright = c.brightness * (1.0 + c.brightness_jitter * float(rng.normal()))
        for t1, t2, factor in faults.camera_dim:
            if t1 <= t < t2:
                bright *= factor
        covered = any(t1 <= t < t2 for t1, t2 in faults.camera_covered)
        glare = 1 if (rng.random() < c.glare_prob
                      or any(t1 <= t < t2 for t1, t2 in faults.camera_glare)) else None
        wb_b, wb_r = (1.0 + c.white_balance_jitter * rng.normal(size=2)).tolist()
        obstacles = None
        if c.show_obstacles:
            obstacles = [(o.center_mm[0], o.center_mm[1], o.radius_mm) for o in sim.obstacles
                         if o.radius_mm is not None and o.shape == "cylinder" and o.active(t)]
        return render_view(
            sim.true_camera, pose, sim.config.floor,
            sim.tape, rng=rng, noise_std=c.noise_std, blur_px=c.blur_px,
            brightness=max(bright, 0.01), glare=glare, covered=covered, gaps=sim.gaps or None,
            obstacles=obstacles, jpeg_quality=c.jpeg_quality, t=t, motion=motion,
            exposure_ms=c.exposure_ms, rolling_shutter_ms=c.rolling_shutter_ms,
            gains=(max(wb_b, 0.05), 1.0, max(wb_r, 0.05)), image_gradient=c.image_gradient,
        )

    def close(self) -> None:
        """No more frames."""
        self.closed = True


__all__ = ["SimCamera", "true_camera"]
