"""The vehicle loop: one robot (simulator or hardware, opened as `gridbt run` opens it)
driven by a VDA 5050 master over MQTT.

One thread owns everything that changes (the record, the held order, the robot): inbound
messages wait in the link's inbox and are taken in that thread, between ticks while
driving (an executive observer) and at the idle rate otherwise. Each drive along the
released base (to its end, or to a node where an action needs the robot standing) is one
gridbt mission (`gridbt.fleet.segment`) run by the executive on the same robot; the tree's
events become order progress and errors; the order's actions run beside it by their
blocking type (`gridbt.fleet.actions`, ticked here between the tree's ticks and while the
robot stands); a state message goes out on every event and at least every
`state_interval_s`.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any

from gridbt.app.compose import Robot, open_robot
from gridbt.bt.context import Operator, RobotContext
from gridbt.bt.tree import build_tree
from gridbt.executive.loop import Executive
from gridbt.fleet.actions import ActionQueue, action_specs, action_types
from gridbt.fleet.factsheet import factsheet_body
from gridbt.fleet.instant import InstantActions
from gridbt.fleet.intake import take_order
from gridbt.fleet.link import Link
from gridbt.fleet.messages import ErrorRecord, VehicleRecord, state_body, visualization_body
from gridbt.fleet.orders import BLOCKING_TYPES, BLOCKING_TYPES_2, OrderRefusal, check_order
from gridbt.fleet.segment import (
    Segment,
    base_nodes,
    build_segment,
    has_horizon,
    remaining_base_m,
)
from gridbt.fleet.settings import Vda5050Config
from gridbt.fleet.topics import Identity, parse_broker
from gridbt.hw.interfaces import SensorFrame
from gridbt.mission.loading import Mission

#: the idle loop's period (instant actions and orders are taken at this rate), s
IDLE_PERIOD_S = 0.05
#: an IR distance below this is a field violation (the tree's obstacle guard), m
FIELD_M = 0.25
#: nearer than this to the end of its base, with a horizon, the robot asks for more, m
NEW_BASE_WITHIN_M = 0.5
#: how the executive's end reasons become state errors: reason word -> error type
ERROR_TYPES = {"collision": "collision", "bumper": "collision", "battery": "batteryLow",
               "line lost": "lineLost", "no route": "noRouteError", "blocked": "blocked"}


@dataclass
class VehicleOptions:
    """Who the vehicle is and how it runs."""

    serial_number: str
    config: Vda5050Config
    realtime: bool = True
    #: simulator on a shared floor: (pose table, this robot's slot, robots on the floor)
    floor: tuple[Any, int, int] | None = None


def identity(mission: Mission, options: VehicleOptions) -> Identity:
    cfg = options.config
    major = int(cfg.version.split(".")[0])
    iface = cfg.interface_name or ("vda5050" if major >= 3 else "uagv")
    return Identity(cfg.manufacturer, options.serial_number, cfg.version, iface)


class Vehicle:
    """A VDA 5050 vehicle: `open()`, `run(stop)` until `stop` is set, `close()`."""

    def __init__(self, mission: Mission, options: VehicleOptions,
                 sent: Any = None, robot: Robot | None = None) -> None:
        self.mission = mission
        self.options = options
        self.cfg = options.config
        self.ident = identity(mission, options)
        host, port = parse_broker(self.cfg.broker)
        self.link = Link(self.ident, host, port, sent=sent)
        self.rec = VehicleRecord(map_id=self.cfg.map_id or mission.grid.name)
        self.operator = Operator()
        self.robot = robot
        self.instant = InstantActions(self)
        self.at_node: str | None = mission.start.node
        self.heading = float(mission.start.heading)
        self.rec.last_node_id = mission.start.node
        self._types = action_types(dict(self.cfg.actions))
        self.actions = ActionQueue(self.rec, self._context, dict(self.cfg.actions),
                                   mission.base_dir, self.changed, self.publish_state)
        self._dirty = True
        self._last_state = -math.inf
        self._state_header = 0
        self._last_vis = -math.inf
        self.ex: Executive | None = None
        self.cancel_requested: str | None = None    # the cancelOrder's actionId
        self._stop: threading.Event = threading.Event()
        #: odometry (mm) at the last read, and what is added to it to report the position:
        #: a line-guided robot knows where it is at a node (`anchor`), odometry in between
        self._odometry = (0.0, 0.0)
        self._offset = (0.0, 0.0)
        self._edge: tuple[str, str] | None = None       # the edge being driven
        self._anchor_odometry = (0.0, 0.0)              # odometry where it was entered

    # ----- life ---------------------------------------------------------------------------
    def open(self) -> None:
        """Open the robot, then the link (ONLINE), then the first state."""
        if self.robot is None:
            self.robot = open_robot(self.mission, self.operator, realtime=self.options.realtime,
                                    floor=self.options.floor)
        self.robot.context.operator = self.operator
        self._sense(self.robot.context.base.read())
        self.link.open()
        self.publish_state()

    def run(self, stop: threading.Event) -> None:
        """Serve orders until `stop` is set; the robot is stopped on every way out."""
        self._stop = stop
        assert self.robot is not None
        try:
            while not stop.is_set():
                self.take_inbox()
                if self._ready_to_drive():
                    self._drive()
                else:
                    self._periodic()      # an event just taken goes out before the wait
                    self._idle()
                self._periodic()
        finally:
            self.actions.abort()      # a signal's output goes off, a wait ends
            self.robot.context.stop()

    def _context(self) -> RobotContext:
        assert self.robot is not None
        return self.robot.context

    def _ready_to_drive(self) -> bool:
        """Trigger what the robot's node and the edge it is to enter hold (§6.10.2: the
        node's actions first; the edge is entered once no action keeps the robot
        standing); True when there is a base to drive and nothing keeps it standing."""
        held = self.rec.held
        self.actions.set_paused(self.operator.paused)
        if held is None or self.operator.paused:
            return False
        self.actions.trigger(held.nodes[0].actions)
        if self.actions.blocks_driving() or len(base_nodes(held)) < 2:
            return False
        first = held.edges[0]
        self.actions.trigger(first.actions, first.edge_id)
        return not self.actions.blocks_driving()

    def close(self, clean: bool = True) -> None:
        """Stop and close the robot; OFFLINE and disconnect."""
        try:
            if self.robot is not None:
                self.robot.context.stop()
                self.robot.close()
        finally:
            self.link.close(clean=clean)

    # ----- messages -----------------------------------------------------------------------
    def now(self) -> float:
        return time.monotonic()

    def publish_state(self) -> None:
        self.rec.paused = self.operator.paused
        self._base_request()
        sent = self.link.publish("state", state_body(self.rec, self.ident.major))
        self._state_header = int(sent["headerId"])
        self._last_state = self.now()
        self._dirty = False

    def publish_factsheet(self) -> None:
        assert self.robot is not None
        self.link.publish("factsheet", factsheet_body(self.mission, self.ident,
                                                      sorted(self._types)))

    def changed(self) -> None:
        """Something the state says has changed: a state goes out at the end of this turn."""
        self._dirty = True

    def _periodic(self) -> None:
        now = self.now()
        if self._dirty or now - self._last_state >= self.cfg.state_interval_s:
            self.publish_state()
        vis = self.cfg.visualization_interval_s
        if vis > 0 and now - self._last_vis >= vis:
            self.link.publish("visualization", visualization_body(self.rec, self.ident.major,
                                                                  self._state_header))
            self._last_vis = now

    def take_inbox(self) -> None:
        """Handle every message waiting (orders, instant actions), in order."""
        while True:
            try:
                name, data, problem = self.link.inbox.get_nowait()
            except Exception:  # noqa: BLE001 - queue.Empty
                return
            if data is None:
                self.error("validationError", "WARNING", f"{name}: {problem}")
            elif name == "order":
                self.take_order(data)
            elif name == "instantActions":
                self.instant.take(data)
                self.actions.set_paused(self.operator.paused)   # in the same state
            if self._dirty:      # one state per event, not one for a burst of them
                self.publish_state()

    def error(self, error_type: str, level: str, text: str,
              references: list[tuple[str, str]] | None = None, v3_type: str | None = None) -> None:
        self.rec.drop_errors(error_type)
        self.rec.errors.append(ErrorRecord(error_type, level, text, list(references or []),
                                           v3_type))
        self.changed()

    def take_order(self, data: dict[str, Any]) -> None:
        try:
            order = check_order(data, self.mission.grid, self.rec.map_id, self._types,
                                BLOCKING_TYPES if self.ident.major >= 3 else BLOCKING_TYPES_2)
            # an action it cannot carry out (bad parameters) refuses the order (Figure 16)
            for actions in [n.actions for n in order.nodes] + [e.actions for e in order.edges]:
                action_specs(actions, dict(self.cfg.actions), self.mission.base_dir)
            taken = take_order(self.rec, order, self.at_node)
        except OrderRefusal as exc:
            self.error(exc.error_type, "WARNING", exc.description, exc.references, exc.v3_type)
            return
        if taken == "new":
            self.actions.forget()
        if taken != "ignored":
            self.changed()

    # ----- sensing ------------------------------------------------------------------------
    def _sense(self, frame: SensorFrame | None) -> None:
        if frame is None:
            return
        pose = frame.odometry
        self._odometry = (pose.x, pose.y)
        x, y = self._position_mm(pose.x, pose.y)
        x, y = x / 1000.0, y / 1000.0
        self.rec.pose = (x, y, math.radians(pose.phi_deg))
        v = frame.velocity
        self.rec.velocity = (v.vx / 1000.0, v.vy / 1000.0, math.radians(v.omega))
        self.rec.battery_v = frame.battery_v
        near = min(frame.distances_m) if frame.distances_m else math.inf
        violation = near < FIELD_M
        if violation != self.rec.field_violation or frame.bumper != self.rec.bumper:
            self.rec.field_violation, self.rec.bumper = violation, frame.bumper
            self.changed()
        if self.rec.last_node_id in self.mission.grid:
            nx, ny = self.mission.grid.position(self.rec.last_node_id)
            self.rec.distance_since_last_node_m = math.hypot(x - nx / 1000.0, y - ny / 1000.0)
        self._base_request()

    def _base_request(self) -> None:
        """`newBaseRequest` (§6.10.3): the robot is within NEW_BASE_WITHIN_M of the end of
        its released base (or stands there) and the order has a horizon to release."""
        held = self.rec.held
        along = self.rec.distance_since_last_node_m if self._edge is not None else 0.0
        want = has_horizon(held) and \
            remaining_base_m(held, self.mission, along) <= NEW_BASE_WITHIN_M
        if want != self.rec.new_base_request:
            self.rec.new_base_request = want
            self.changed()

    def _position_mm(self, ox: float, oy: float) -> tuple[float, float]:
        """Where the robot is (mm): on an edge, the distance driven since the node it left
        laid along the edge (the robot follows the tape; odometry's heading drift does not
        move it off it); else odometry shifted to the last node."""
        if self._edge is None:
            return ox + self._offset[0], oy + self._offset[1]
        grid = self.mission.grid
        (ax, ay), (bx, by) = grid.position(self._edge[0]), grid.position(self._edge[1])
        length = math.hypot(bx - ax, by - ay) or 1.0
        ux, uy = (bx - ax) / length, (by - ay) / length
        sx, sy = self._anchor_odometry
        d = min(math.hypot(ox - sx, oy - sy), length)
        return ax + ux * d, ay + uy * d

    def on_edge(self, edge: tuple[str, str]) -> None:
        """The robot has left node edge[0] along the tape to edge[1]."""
        if self._edge != edge:
            self._edge = edge
            self._anchor_odometry = self._odometry

    def anchor(self, node: str) -> None:
        """The robot stands on `node`: the reported position is the node's from here on
        (odometry's drift up to now dropped)."""
        nx, ny = self.mission.grid.position(node)
        self._offset = (nx - self._odometry[0], ny - self._odometry[1])
        self._edge = None
        self.rec.pose = (nx / 1000.0, ny / 1000.0, self.rec.pose[2])
        self.rec.distance_since_last_node_m = 0.0

    def _idle(self) -> None:
        """Stand: sense, keep the (simulated) clock going, wait a period."""
        assert self.robot is not None
        ctx = self.robot.context
        ctx.stop()
        if self.rec.driving:
            self.rec.driving = False
            self.changed()
        self._sense(ctx.base.read())
        self.actions.tick(driving=False, sensed=False)
        # wait for a message or a period, whichever comes first, then bring the simulated
        # world up to the time that passed (a wall clock has passed it already)
        t0 = time.monotonic()
        self.link.arrived.wait(IDLE_PERIOD_S)
        self.link.arrived.clear()
        if hasattr(ctx.clock, "advance_to"):
            ctx.clock.sleep_until(ctx.clock.now() + (time.monotonic() - t0))

    # ----- driving ------------------------------------------------------------------------
    def _drive(self) -> None:
        """Run the released base as one gridbt mission, taking messages between ticks."""
        assert self.robot is not None and self.rec.held is not None
        seg = build_segment(self.mission, self.rec.held, self.heading)
        robot = self.robot
        tree = build_tree(seg.mission)
        tracker = _Tracker(self, seg)
        ex = Executive(seg.mission, tree, robot.context, truth=robot.truth,
                       tape_node=robot.tape_node, observers=[tracker], settle=None)
        self.ex = ex
        self.cancel_requested = None
        try:
            summary = ex.run()
        finally:
            self.ex = None
            robot.context.stop()
        nav = ex.nav
        self.heading = float(nav.heading)
        self.at_node = nav.node if nav.edge is None else None
        self.rec.driving = False
        self._sense(robot.context.base.read())
        # SUCCESS: at the drive's end; its actions run, then the next drive or order
        if summary.status == "SUCCESS":
            self.changed()
            return
        if self.cancel_requested is not None:
            self.instant.cancelled(self.cancel_requested)
        elif not self._stop.is_set():
            reason = summary.reason or "failed"
            detail = summary.extra.get("detail")
            kind = next((t for w, t in ERROR_TYPES.items() if w in reason), "orderFailed")
            self._fail_order(kind, f"{reason}" + (f": {detail}" if detail else ""))
        self.changed()

    def _fail_order(self, kind: str, text: str) -> None:
        """A guard or a failure ended the base: the order is dropped with its error, the
        robot stays stopped and takes the next order."""
        self.actions.abort()
        self.rec.held = None
        self.rec.drop_errors("obstacleAhead")
        self.error(kind, "FATAL" if kind in ("collision", "batteryLow") else "WARNING", text,
                   [("orderId", self.rec.order_id)])

    def abort_actions(self) -> None:
        """Every order action not done is stopped and FAILED (a cancel)."""
        self.actions.abort()

    def request_cancel(self, action_id: str) -> bool:
        """cancelOrder: end the running base at the next tick (the executive stops the
        robot at once, where it is on the tape). False when there is no order."""
        if not self.rec.busy() and self.ex is None:   # idle: done, cancelled or none
            return False
        self.cancel_requested = action_id
        if self.ex is not None:
            self.ex.request_end("cancelled", f"cancelOrder {action_id}")
        else:
            self.instant.cancelled(action_id)
        return True


class _Tracker:
    """Executive observer: messages between ticks, and the tree's events as order progress
    (node reached, edge started, actions RUNNING / FINISHED, pause, guards)."""

    def __init__(self, vehicle: Vehicle, seg: Segment) -> None:
        self.v = vehicle
        self.seg = seg

    def __call__(self, ex: Executive) -> None:
        v, rec = self.v, self.v.rec
        if v._stop.is_set():
            ex.request_end("terminated", "the vehicle was stopped")
        if ex.sensors is not None:
            v._sense(ex.sensors)
        for ev in ex.context.events:
            kind = ev.get("event")
            if kind == "stop reached":
                self._reached(int(ev["stop"]))
            elif kind in ("edge started", "edge resumed"):
                edge = ev.get("edge") or []
                if len(edge) == 2:
                    v.on_edge((str(edge[0]), str(edge[1])))
                rec.driving = True
                v.at_node = None
                v.changed()
            elif kind == "obstacle":
                edge = "→".join(ev.get("edge") or [])
                v.error("obstacleAhead", "WARNING", f"stopped on {edge}: the IR sensors see "
                        f"something {float(ev.get('distance_mm', 0)) / 1000:.2f} m ahead "
                        "(another robot or an obstacle); waiting for the way to clear",
                        [("edgeId", edge)])
            elif kind == "obstacle cleared":
                rec.drop_errors("obstacleAhead")
                v.changed()
            elif kind == "contact":
                v.error("collision", "FATAL", "the bumper touched something",
                        [("edgeId", "→".join(ev.get("edge") or []))])
            elif kind in ("paused", "resumed"):
                v.changed()
            elif kind == "line lost":
                v.error("lineLost", "WARNING", "the camera lost the tape")
            elif kind == "line found":
                rec.drop_errors("lineLost")
                v.changed()
        sp = ex.context.setpoint
        driving = bool(sp.vx or sp.vy or sp.omega)
        if driving != rec.driving:
            rec.driving = driving
            v.changed()
        v.actions.set_paused(v.operator.paused)
        v.actions.tick(driving=driving, sensed=True)
        v.take_inbox()
        v._periodic()

    def _reached(self, number: int) -> None:
        v, rec = self.v, self.v.rec
        node = self.seg.stop_nodes[number - 1]
        held = rec.held
        if held is not None:
            idx = next((i for i, n in enumerate(held.nodes) if n is node), None)
            if idx is not None:
                v.actions.left_edge({e.edge_id for e in held.edges[:idx]})
                held.nodes = held.nodes[idx:]
                held.edges = held.edges[idx:]
        rec.last_node_id, rec.last_node_seq = node.node_id, node.sequence_id
        v.at_node = node.node_id
        v.anchor(node.node_id)
        # traversed: the node's actions, and (driving on) the next edge's (§6.10.2)
        v.actions.trigger(node.actions)
        if held is not None and number < len(self.seg.stop_nodes) and held.edges:
            v.actions.trigger(held.edges[0].actions, held.edges[0].edge_id)
        v.changed()
