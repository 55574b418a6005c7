"""FollowLine: follow the tape along one edge; the edges of a straight run are one motion.

Consecutive straight edges of a route form a *run* (`LineRun`): one line follower, one
progress along the run (re-localised by the crossing at every node it passes) and one
speed profile that brakes only for the run's end (a turn, the goal, a stop with actions).
The tree still has one `Follow line` per edge: each is done when the robot passes (or,
for the run's last edge, stops at) its end node.
"""

from __future__ import annotations

import math

from py_trees.common import Status

from gridbt.bt.context import FRAME, Arrival
from gridbt.bt.guard_config import GuardsConfig
from gridbt.bt.skills.base import LineWatcher, Skill
from gridbt.bt.skills.markers import RunMarkers
from gridbt.control.calib_check import CalibrationCheck
from gridbt.control.config import ControlConfig
from gridbt.control.evidence import node_evidence
from gridbt.control.frame_delay import FrameDelay
from gridbt.control.geometry import OdometryHistory
from gridbt.control.line_follower import LineFollower
from gridbt.control.progress import RunProgress
from gridbt.control.regulation import speed_cap
from gridbt.hw.interfaces import Pose
from gridbt.perception.observation import LineObservation, VisionConfig

#: a crossing nearer than this ahead is under the camera's near edge (`RunProgress.update`
#: takes none nearer), mm
NEAREST_SIGHTING_MM = 150.0


class LineRun:
    """What the Follow line skills of one straight run share (built by the tree builder).

    State kept across a pause (the skills' `start()` resumes from it): the progress along
    the run (distance done, node estimates and crossing sightings), the follower's line in
    the odometry frame and its history, the detector's column tracking, the lost-line
    bookkeeping (where and when the line was lost, the sweep), and the stop phase of the
    run's last edge (settling, the creeps already made).
    """

    def __init__(self, edges: list[tuple[str, str]], lengths_mm: list[float],
                 control: ControlConfig, guards: GuardsConfig,
                 vision: VisionConfig | None = None,
                 limits_mm_s: list[float | None] | None = None,
                 crossings: list[bool] | None = None,
                 markers: RunMarkers | None = None) -> None:
        self.edges = list(edges)
        #: per edge, is there tape across the line at its end node (the camera can see a
        #: crossing there)? The end of a line of tape has none.
        self.crossings: list[bool] = list(crossings or [True] * len(edges))
        #: the markers beside the run's nodes (they check the node count), or None
        self.markers = markers
        #: per edge, its speed limit (an edge rule), mm/s; None: the cruise speed
        self.limits_mm_s: list[float | None] = list(limits_mm_s or [None] * len(edges))
        self.control = control
        self.guards = guards
        self.history = OdometryHistory(control.history_s)
        self.follower = LineFollower(control, self.history)
        self.progress = RunProgress(lengths_mm, control, self.history)
        self.watcher = LineWatcher(vision)
        self.moving = False                   # handed from one edge to the next at speed
        self.lost_since: float | None = None  # clock time the line was lost
        self.lost_at_mm: float | None = None  # distance along the run then
        self.sweep_start: float | None = None
        self.phase: str | None = None         # None (driving), "settle", "crawl", "done"
        self.phase_since = 0.0
        self.crawl_to_mm = 0.0
        self.crawl_from_mm = 0.0
        self.begun_at = -math.inf              # frames exposed before it show something else
        self.crawls = 0
        self.interrupted_at: float | None = None  # clock time a pause or a guard stopped it
        #: clock time the stop node went out of the camera's view (under its near edge):
        #: frames exposed before it may still show the node's crossing
        self.out_of_view_at: float | None = None
        self.delay_reported_ms: float | None = None  # the frame delay last in the trace
        self.lost_reason: str | None = None   # why the detector last lost the tape

    @property
    def last(self) -> int:
        return len(self.edges) - 1

    def begin(self, odom: Pose, now: float) -> None:
        """Start the run from rest here: the line is the robot's heading until tape is seen."""
        self.progress.start(odom)
        self.follower.reset(odom, now)
        self.follower.hold_heading(odom, now)
        self.begun_at = now
        self.lost_since = self.lost_at_mm = self.sweep_start = None
        self.phase = None
        self.crawls = 0
        self.out_of_view_at = None
        if self.follower.timing is not None:
            # another line of tape from here (a turn's last frames already show it)
            self.follower.timing.new_segment(keep_s=1.0)

    def resume(self, odom: Pose, now: float) -> None:
        """Continue from rest after a pause or a guard, from where the robot stands: the
        progress (what the body coasted while it stopped counts), the tracked line (held on
        odometry, so still where the tape is) and the end-zone state stay; only the speeds
        start from rest. A loss or a sweep in progress goes on where it was, the time the
        run was interrupted not counted (so a pause neither hides nor prolongs a loss)."""
        self.progress.resume(odom)
        self.follower.reset(odom, now, keep_line=True)
        self.moving = False
        away = 0.0 if self.interrupted_at is None else max(0.0, now - self.interrupted_at)
        self.interrupted_at = None
        if self.lost_since is not None:
            self.lost_since += away
        if self.sweep_start is not None:
            self.sweep_start += away
        if self.phase == "crawl":
            self.phase = "settle"
        self.phase_since = now


class FollowLine(Skill):
    """Follow line A→D — camera → detect_line → pure pursuit → set_velocity, until the edge is done.

    A lost line (a gap, glare, an edge that starts where no tape is in view) is coasted on
    odometry and the last line for `guards.line_coast_mm`; then the robot stops and sweeps
    slowly left and right to re-acquire the tape; still lost after `guards.recovery_s` →
    FAILURE "line lost" ("too dark" when the frames were too dark to look in). The run's
    last edge ends at rest on its node (confirmed by the
    node's crossing when one was seen: `arrival`), creeping the rest of the way when it
    stopped more than `control.arrive_tolerance_mm` off. After a pause the edge continues
    with what remains. On an edge with a
    speed limit (an edge rule) the set-point's speed, lateral correction included, never
    exceeds it, and the run brakes for it before it enters that edge.
    """

    def __init__(self, index: int, edge: tuple[str, str], length_mm: float,
                 control: ControlConfig, guards: GuardsConfig,
                 vision: VisionConfig | None = None, name: str | None = None,
                 run: LineRun | None = None, k: int = 0) -> None:
        super().__init__(name or f"Follow line {edge[0]}→{edge[1]}", index, vision)
        self.edge = edge
        self.length_mm = length_mm
        self.control = control
        self.guards = guards
        self.run = run if run is not None else LineRun([edge], [length_mm], control, guards,
                                                       vision)
        self.k = k if run is not None else 0
        self.watcher = self.run.watcher       # the column tracking goes on along the run
        self._started = False

    # the run's parts, for tests and the trace
    @property
    def follower(self) -> LineFollower:
        return self.run.follower

    @property
    def progress(self) -> RunProgress:
        return self.run.progress

    @property
    def is_last(self) -> bool:
        """Does the run stop at this edge's end node?"""
        return self.k == self.run.last

    def start(self) -> None:
        odom = self.sensors.odometry
        now = self.context.clock.now()
        run = self.run
        ctx = self.context
        if ctx.frame_delay is None:               # the run's first line: measure from here
            ctx.frame_delay = FrameDelay(self.control.frame_delay_ms)
        run.follower.timing = ctx.frame_delay
        if ctx.calibration is None and ctx.camera_model is not None:
            ctx.calibration = CalibrationCheck(ctx.camera_model)
        if ctx.calibration is not None:
            run.progress.correct = ctx.calibration.correct
        if not run.progress.started:
            run.begin(odom, now)
            self.context.event("edge started", edge=list(self.edge))
        elif run.moving and not self._started:
            self.context.event("edge started", edge=list(self.edge), through=True)
        else:
            run.resume(odom, now)
            self.context.event("edge resumed", edge=list(self.edge),
                               remaining_mm=round(run.progress.remaining_mm(self.k), 1))
        self._started = True
        nav = self.nav
        nav.edge = self.edge
        nav.last_node = self.edge[0]
        nav.arrival = None

    def step(self) -> Status:
        odom = self.sensors.odometry
        now = self.context.clock.now()
        run = self.run
        if run.follower.timing is not None:
            run.follower.timing.note_odometry(now, odom)
        obs = self.observe_line()
        self._sense(obs, odom, now)
        progress = run.progress
        calib = self.context.calibration
        off = calib.estimate().off() if calib is not None else None
        if off is not None:
            return self.fail("calibration off", f"re-measure {off}: the crossings seen on the "
                             "way disagree with the calibration beyond its bounds")
        if self.is_last and run.out_of_view_at is None \
                and progress.remaining_mm() < NEAREST_SIGHTING_MM:
            run.out_of_view_at = now
        self.nav.edge_travelled_mm = progress.travelled_mm - progress.start_of(self.k)
        if not self.is_last:
            if progress.travelled_mm >= progress.nodes_mm[self.k]:
                return Status.SUCCESS          # through the node at speed
        elif run.phase is not None or progress.remaining_mm() <= self.control.stop_margin_mm:
            return self._stop(odom, now)
        if run.lost_since is not None:
            coasted = progress.travelled_mm - (run.lost_at_mm or 0.0)
            lost_for = now - run.lost_since
            if coasted >= self.guards.line_coast_mm or lost_for >= self.guards.line_lost_s:
                if run.sweep_start is None:
                    run.sweep_start = now
                    run.follower.halt()
                    self.context.event("recovery sweep", coasted_mm=round(coasted, 1))
                run.follower.ungate()            # the sweep takes whatever tape it finds
                if now - run.sweep_start >= self.guards.recovery_s:
                    if (run.lost_reason or "").startswith("too dark"):
                        return self.fail("too dark", f"{run.lost_reason} on "
                                         f"{self.edge[0]}→{self.edge[1]} for {lost_for:.1f} s")
                    return self.fail("line lost", f"no tape on {self.edge[0]}→{self.edge[1]} "
                                     f"for {lost_for:.1f} s ({coasted:.0f} mm) after a "
                                     "recovery sweep")
                return self._sweep(now)
        cap = speed_cap(self.control, limits_mm_s=run.limits_mm_s,
                        starts_mm=[progress.start_of(j) for j in range(len(run.edges))],
                        k=self.k, travelled_mm=progress.travelled_mm,
                        distances_m=self.sensors.distances_m,
                        obstacle_m=self.guards.obstacle_m)
        cmd = run.follower.command(odom, now, progress.remaining_mm(),
                                   speed_limit_mm_s=cap.forward_mm_s,
                                   measured_mm_s=self.sensors.velocity.vx)
        vx, vy = cap.apply(cmd.vx, cmd.vy)
        self.context.command(vx, vy, cmd.omega)
        return Status.RUNNING

    def _sense(self, obs: LineObservation | None, odom: Pose, now: float) -> None:
        """A new frame: the line to the follower, the crossing to the progress, and the
        lost-line bookkeeping (a lost line in the end zone is expected: the camera looks
        past the node, where a border edge's tape ends)."""
        run = self.run
        stamp = obs.stamp if obs is not None else None
        exposed = run.follower.exposed_at(stamp) if stamp is not None else None
        early = exposed is not None and exposed < run.begun_at
        run.progress.update(odom, None if early else obs, stamp, exposed)
        if run.markers is not None and obs is not None and stamp is not None and not early:
            then = run.history.at(exposed if exposed is not None else stamp) or odom
            run.markers.see(self.bb.get(FRAME).image, self.context.camera_model, run.progress,
                            then, self.context.event)
        if obs is None or stamp is None or (exposed is not None and exposed < run.begun_at):
            if run.follower.in_end_zone:
                run.lost_since = run.lost_at_mm = None
            return                  # no new frame, or one taken before the run (in a turn)
        if obs.lost:
            run.lost_reason = obs.reason
        if run.follower.observe(obs, stamp):      # tape in view (both rows, or one)
            self._measure_delay(stamp, now)
            if run.lost_since is not None:
                self.context.event("line found", after_s=round(now - run.lost_since, 2))
                if run.sweep_start is not None:
                    run.follower.reset(odom, now, keep_line=True)
            run.lost_since = run.lost_at_mm = run.sweep_start = None
        elif run.follower.in_end_zone:
            run.lost_since = run.lost_at_mm = None
        elif run.lost_since is None:
            run.lost_since, run.lost_at_mm = now, run.progress.travelled_mm
            self.context.event("line lost", reason=obs.reason)

    def _measure_delay(self, stamp: float, now: float) -> None:
        """The frame's tape line to the frame-delay measurement; when the delay moved, the
        run's crossings are placed again (and the trace told, every 5 ms)."""
        run = self.run
        timing, fit = run.follower.timing, run.follower.last_fit
        if timing is None or fit is None or not timing.auto:
            return
        before, was = timing.delay_s, timing.estimate().measured
        timing.note_line(stamp, now, fit[0], fit[1])
        calib = self.context.calibration
        if calib is not None and timing.estimate().measured and not was:
            calib.forget()        # what it gathered was placed with the wrong delay
        run.progress.redelay(timing.delay_s - before)
        ms = timing.delay_s * 1000.0
        if run.delay_reported_ms is None or abs(ms - run.delay_reported_ms) >= 5.0:
            run.delay_reported_ms = ms
            self.context.event("frame delay", **timing.estimate().to_json())

    def _stop(self, odom: Pose, now: float) -> Status:
        """The run's end: zero, wait for the body to come to rest, creep the rest of the way
        if it stopped off the node, then done."""
        run, cfg = self.run, self.control
        if run.phase is None:
            run.phase, run.phase_since = "settle", now
            run.follower.halt()
        if run.phase == "crawl":
            left = run.crawl_to_mm - run.progress.travelled_mm
            coast = abs(self.sensors.velocity.vx) * cfg.body_lag_s   # the lag still to come
            if abs(left) <= max(1.0, coast) or left * (run.crawl_to_mm - run.crawl_from_mm) < 0 \
                    or now - run.phase_since > 3.0:
                run.phase, run.phase_since = "settle", now
                run.follower.halt()
            else:
                cmd = run.follower.crawl(odom, now, left)
                self.context.command(cmd.vx, cmd.vy, cmd.omega)
                return Status.RUNNING
        self.context.stop()
        v = self.sensors.velocity
        resting = math.hypot(v.vx, v.vy) <= cfg.rest_speed_mm_s and abs(v.omega) <= 2.0
        if not resting and now - run.phase_since < cfg.rest_timeout_s:
            return Status.RUNNING
        seen = run.follower.last_exposed
        if run.out_of_view_at is not None and (seen is None or seen < run.out_of_view_at) \
                and now - run.phase_since < cfg.max_obs_age_s:
            return Status.RUNNING     # a late camera may still show the node's crossing
        residual = run.progress.remaining_mm()
        if abs(residual) > cfg.arrive_tolerance_mm and run.crawls < 2:
            run.crawls += 1
            run.phase, run.phase_since = "crawl", now
            run.crawl_from_mm = run.progress.travelled_mm
            run.crawl_to_mm = run.progress.travelled_mm + residual
            self.context.event("creep", distance_mm=round(residual, 1))
            return Status.RUNNING
        run.phase = "done"
        return Status.SUCCESS

    def _sweep(self, now: float) -> Status:
        """Recovery: stand still and turn slowly left and right of the heading at the loss."""
        run = self.run
        assert run.sweep_start is not None
        amp = self.guards.recovery_sweep_deg
        rate = min(self.control.turn_speed_deg_s, 30.0)
        period = 4.0 * amp / rate
        phase = ((now - run.sweep_start) / period) % 1.0
        # triangle: 0→+amp→0→−amp→0 as phase goes 0→1; omega is its derivative
        omega = rate if phase < 0.25 or phase >= 0.75 else -rate
        self.context.command(0.0, 0.0, omega)
        return Status.RUNNING

    def finish(self) -> None:
        nav = self.nav
        run = self.run
        nav.node = self.edge[1]
        nav.edge = None
        nav.edge_travelled_mm = 0.0
        confirmed = run.progress.confirmed(self.k)
        how = "crossing" if confirmed else "odometry"
        calib = self.context.calibration
        if calib is not None:             # the node's sightings to the self-check
            before = calib.estimate()
            calib.add_node(list(zip(run.progress.sighting_s[self.k],
                                    [d for _, d in run.progress.sightings[self.k]],
                                    strict=True)))
            if self.is_last:
                calib.add_run(run.progress.crab_deg, run.progress.travelled_mm)
            after = calib.estimate()
            if after != before:
                self.context.event("calibration check", **after.to_json())
                if (after.correcting or before.correcting) and not self.is_last:
                    run.progress.recorrect()    # (a run at its stop keeps where it stopped)
        if self.is_last:
            run.moving = False
            line = run.follower.current_line(self.sensors.odometry)
            line_deg = None if line is None else self.sensors.odometry.phi_deg + line[0]
            evidence = node_evidence(run.progress, self.k, self.edge[1], self.control,
                                     crossing=run.crossings[self.k])
            nav.arrival = Arrival(self.edge[1], how, round(run.progress.remaining_mm(), 1),
                                  True, run.progress.crossing_heading_deg(self.k), line_deg,
                                  evidence)
            self.context.event("edge done", edge=list(self.edge), arrival=how,
                               residual_mm=nav.arrival.residual_mm,
                               relocalised=len(run.progress.sightings[self.k]),
                               evidence=evidence.to_json())
        else:
            run.moving = True
            self.context.event("edge done", edge=list(self.edge), through=True,
                               relocalised=len(run.progress.sightings[self.k]),
                               crossing=how == "crossing")

    def interrupted(self, new_status: Status) -> None:
        self.context.stop()
        self.run.moving = False
        self.run.follower.halt()
        self.run.interrupted_at = self.context.clock.now()
        if self._started:
            self.nav.edge_travelled_mm = (self.run.progress.travelled_mm
                                          - self.run.progress.start_of(self.k))

