"""Recording a run for Foxglove: an MCAP file, a live WebSocket view, or both.

`gridbt run --mcap RUN.mcap` and `--foxglove [HOST:]PORT` attach a `RunRecorder` as a
tick observer; `gridbt replay TRACE --mcap RUN.mcap` feeds a recorded trace to the same
`Recorder`. Both read the per-tick trace record, so a live run and a replayed trace give
the same messages (a trace has no camera images: those come from live runs only).

Channels, all in the foxglove-sdk's own schemas, on the run's clock (mission time: the
seconds since the run began; log time and header stamps alike), lengths in metres:

- ``/robot/pose`` (foxglove.PoseInFrame): the robot, ground truth in the simulator and
  odometry on the robot; one per tick.
- ``/robot/odometry`` (foxglove.PoseInFrame): the base's odometry; one per tick.
- ``/grid`` (foxglove.SceneUpdate): tape, node names, the planned and abandoned routes,
  blocked edges and the obstacles on the floor; whenever one of them changes.
- ``/camera/image`` (foxglove.CompressedImage): each frame the line detector saw (JPEG).
- ``/camera/line`` (foxglove.ImageAnnotations): the detected line points on that frame.
- ``/tree`` (gridbt.Tree, JSON): every node's status and the active behaviour; whenever a
  status or the tree changes (the latest message holds until the next).
- ``/events`` (foxglove.Log): the run's events (planned, obstacle, blocked, replanned, …).
"""

from __future__ import annotations

import ipaddress
import json
import logging
import math
import stat
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

try:
    import foxglove
    from foxglove.channels import (
        CompressedImageChannel,
        ImageAnnotationsChannel,
        LogChannel,
        PoseInFrameChannel,
        SceneUpdateChannel,
    )
    from foxglove.messages import (
        CircleAnnotation,
        Color,
        CompressedImage,
        CubePrimitive,
        CylinderPrimitive,
        ImageAnnotations,
        LinePrimitive,
        LinePrimitiveLineType,
        Log,
        LogLevel,
        Point2,
        Point3,
        PointsAnnotation,
        PointsAnnotationType,
        Pose,
        PoseInFrame,
        Quaternion,
        SceneEntity,
        SceneUpdate,
        TextPrimitive,
        Timestamp,
        Vector3,
    )
except ImportError:  # no foxglove-sdk wheel for this platform: runs work, recording says why
    foxglove = None  # type: ignore[assignment]

from gridbt.errors import GridbtError, InputError
from gridbt.telemetry.outputs import warn_output
from gridbt.telemetry.replay.run import event_level, event_text, route_states
from gridbt.telemetry.trace import TreeState

if TYPE_CHECKING:
    from gridbt.executive.record import TickRecord

#: topic -> schema name, as a reader of the MCAP file sees them.
TOPICS = {
    "/robot/pose": "foxglove.PoseInFrame",
    "/robot/odometry": "foxglove.PoseInFrame",
    "/grid": "foxglove.SceneUpdate",
    "/camera/image": "foxglove.CompressedImage",
    "/camera/line": "foxglove.ImageAnnotations",
    "/tree": "gridbt.Tree",
    "/events": "foxglove.Log",
}

WORLD = "world"
CAMERA = "camera"

TREE_SCHEMA = {
    "title": "gridbt.Tree",
    "description": "The behaviour tree at one tick: every node with its status.",
    "type": "object",
    "properties": {
        "tick": {"type": "integer"},
        "t": {"type": "number", "description": "mission time, s"},
        "status": {"type": "string", "description": "the root's status"},
        "active": {"type": ["string", "null"], "description": "the running leaf"},
        "nodes": {"type": "array", "items": {"type": "object", "properties": {
            "id": {"type": "integer"}, "name": {"type": "string"}, "kind": {"type": "string"},
            "parent": {"type": ["integer", "null"]}, "depth": {"type": "integer"},
            "status": {"type": "string", "enum": ["INVALID", "RUNNING", "SUCCESS", "FAILURE"]},
        }}},
    },
}


def parse_listen(text: str) -> tuple[str, int]:
    """`[HOST:]PORT` -> (host, port); the host is an IP address, 127.0.0.1 by default.

    The host is never looked up by name (``localhost`` is 127.0.0.1), so a typo cannot
    send anything anywhere.
    """
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = "127.0.0.1", text
    host = host.strip("[]") or "127.0.0.1"
    if host == "localhost":
        host = "127.0.0.1"
    try:
        ipaddress.ip_address(host)
    except ValueError:
        raise InputError(f"--foxglove {text}: {host!r} is not an IP address "
                         "(use [HOST:]PORT, e.g. 8765 or 127.0.0.1:8765)") from None
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise InputError(f"--foxglove {text}: {port!r} is not a port (0-65535)")
    check_own_address(host, f"--foxglove {text}")
    return host, int(port)


def check_own_address(host: str, what: str) -> None:
    """Refuse (InputError) an address this machine cannot listen on: not one of its own
    (found by binding a socket to it, port 0: nothing is sent, no other host contacted),
    or a multicast or broadcast address (which a bind may take, but nobody can reach)."""
    import errno
    import socket

    ip = ipaddress.ip_address(host)
    if ip.is_multicast or (ip.version == 4 and int(ip) == 0xFFFFFFFF):  # the broadcast one
        raise InputError(f"{what}: {host} is a multicast or broadcast address, not one this "
                         "machine can serve on (use 127.0.0.1)")
    family = socket.AF_INET6 if ip.version == 6 else socket.AF_INET
    try:
        with socket.socket(family, socket.SOCK_STREAM) as probe:
            probe.bind((host, 0))
    except OSError as exc:
        if exc.errno == errno.EADDRNOTAVAIL:
            raise InputError(f"{what}: this machine has no address {host} (give one of its "
                             "own, such as 127.0.0.1)") from None
        raise InputError(f"{what}: cannot listen on {host}: {exc.strerror or exc}") from None


def _ns(t: float) -> int:
    return max(0, int(round(t * 1e9)))


def _stamp(t: float) -> Any:
    ns = _ns(t)
    return Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def _quat(phi_deg: float) -> Any:
    half = math.radians(phi_deg) / 2.0
    return Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def _pose(x_mm: float, y_mm: float, phi_deg: float, z_m: float = 0.0) -> Any:
    return Pose(position=Vector3(x=x_mm / 1000.0, y=y_mm / 1000.0, z=z_m),
                orientation=_quat(phi_deg))


class _WriteErrors(logging.Handler):
    """Catches what the foxglove-sdk logs (through Python logging, logger ``foxglove``)
    when a message cannot be written to the MCAP file (a full disk: one error per message
    from then on): the first error is said once, as one warning line, the rest dropped."""

    def __init__(self, flag: str, path: Path) -> None:
        super().__init__(logging.WARNING)  # the sdk logs write errors as warnings
        self.flag, self.path = flag, path
        self.first: str | None = None

    def emit(self, record: logging.LogRecord) -> None:
        if self.first is not None:
            return
        text = record.getMessage()
        self.first = "No space left on device" if "StorageFull" in text else text
        warn_output(self.flag, str(self.path), self.first, "recording stopped")


class Sinks:
    """A foxglove Context with its sinks: an MCAP writer and/or a WebSocket server.

    A file that cannot be written to any more (a full disk) stops being written with one
    warning line; the run and the live view go on.
    """

    def __init__(self, mcap: str | Path | None = None, listen: tuple[str, int] | None = None,
                 flag: str = "--mcap") -> None:
        if foxglove is None:
            raise GridbtError("recording for Foxglove needs the foxglove-sdk package "
                              "(pip install foxglove-sdk)") from None

        self.context = foxglove.Context()
        self.path = None if mcap is None else Path(mcap)
        self.host = None if listen is None else listen[0]
        self.writer = None
        self.server = None
        self.flag = flag
        self._errors: _WriteErrors | None = None
        if self.path is not None:
            if self.path.is_dir():
                raise InputError(f"{flag} {mcap}: is a directory")
            if not self.path.resolve().parent.is_dir():
                raise InputError(f"{flag} {mcap}: cannot write: no such directory")
            try:
                self.writer = foxglove.open_mcap(self.path, allow_overwrite=True,
                                                 context=self.context)
            except OSError as exc:
                raise InputError(f"{flag} {mcap}: cannot write: {exc.strerror or exc}") from None
            self._errors = _WriteErrors(flag, self.path)
            logger = logging.getLogger("foxglove")
            logger.addHandler(self._errors)
            logger.propagate = False
        if listen is not None:
            host, port = listen
            try:
                self.server = foxglove.start_server(name="gridbt", host=host, port=port,
                                                    context=self.context)
            except RuntimeError as exc:
                self.close(keep=False)
                raise InputError(f"--foxglove {host}:{port}: cannot listen: "
                                 f"{str(exc).removeprefix('FoxgloveError: ')}") from None

    @property
    def url(self) -> str | None:
        """ws://HOST:PORT of the live view, or None."""
        if self.server is None or self.host is None:
            return None
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.server.port}"

    @property
    def failed(self) -> bool:
        """Whether writing the file has failed (nothing more reaches it)."""
        return self._errors is not None and self._errors.first is not None

    def close(self, keep: bool = True) -> None:
        """Finish the MCAP file (or remove it when `keep` is False: a regular file only,
        never a device) and stop the server. A file that cannot be finished is one warning."""
        if self.writer is not None:
            writer, self.writer = self.writer, None
            try:
                writer.close()
            except (RuntimeError, OSError) as exc:
                if not self.failed:
                    warn_output(self.flag, str(self.path), exc)
            if not keep and self.path is not None:
                with _suppress_os():
                    if stat.S_ISREG(self.path.lstat().st_mode):
                        self.path.unlink()
        if self._errors is not None:
            logger = logging.getLogger("foxglove")
            logger.removeHandler(self._errors)
            logger.propagate = True
            self._errors = None
        if self.server is not None:
            self.server.stop()
            self.server = None


class Recorder:
    """Trace records (and camera frames) in, messages on the run's channels out."""

    def __init__(self, context: Any) -> None:
        self.pose = PoseInFrameChannel("/robot/pose", context=context)
        self.odometry = PoseInFrameChannel("/robot/odometry", context=context)
        self.grid = SceneUpdateChannel("/grid", context=context)
        self.image = CompressedImageChannel("/camera/image", context=context)
        self.line = ImageAnnotationsChannel("/camera/line", context=context)
        self.tree = foxglove.Channel(
            "/tree", context=context, message_encoding="json",
            schema=foxglove.Schema(name="gridbt.Tree", encoding="jsonschema",
                                   data=json.dumps(TREE_SCHEMA).encode()))
        self.events = LogChannel("/events", context=context)
        self.state = TreeState()
        self.map: dict[str, Any] | None = None
        self.routes: list[list[str]] = []
        self.replanned: list[bool] = []   # per route: made by a re-plan (see route_states)
        self.blocked: list[list[str]] | None = None
        self._scene_key: Any = None
        self._line_stamp: Any = None
        self.records = 0

    # ----- one tick ---------------------------------------------------------------------
    def record(self, rec: dict[str, Any], image: np.ndarray | None = None) -> None:
        """Log one tick's messages; `image` is the camera frame the detector saw this tick."""
        t = float(rec["t"])
        log_time = _ns(t)
        if self.map is None and isinstance(rec.get("map"), dict):
            self.map = rec["map"]
            self.blocked = [list(e) for e in self.map.get("blocked") or []]
        self.state.apply(rec)
        tree_changed = any(k in rec for k in ("tree", "tree_added", "tree_removed", "changes"))
        for ev in rec.get("events") or []:
            if ev.get("event") in ("planned", "replanned") and ev.get("route"):
                self.routes.append([str(n) for n in ev["route"]])
                self.replanned.append(ev["event"] == "replanned")
            if ev.get("event") == "blocked" and isinstance(ev.get("blocked"), list):
                self.blocked = [list(e) for e in ev["blocked"]]
        self._log_grid(t)
        self._log_poses(rec, t)
        self._log_camera(rec, image)
        if tree_changed or self.records == 0:  # the latest message holds until the next
            self.tree.log({"tick": rec["tick"], "t": t, "status": rec.get("status"),
                           "active": rec.get("active"), "nodes": self.state.snapshot()},
                          log_time=log_time)
        self._log_events(rec, t)
        self.records += 1

    def _log_poses(self, rec: dict[str, Any], t: float) -> None:

        odom = (rec.get("sensors") or {}).get("odom")
        truth = rec.get("truth")
        source = (self.map or {}).get("pose", "truth" if truth else "odometry")
        if source == "truth" and truth:
            phi = rec.get("truth_phi_deg", odom[2] if odom else 0.0)
            pose = _pose(truth[0], truth[1], phi)
        elif odom:
            pose = _pose(*odom)
        else:
            pose = _pose(0.0, 0.0, 0.0)  # no reading this tick: still one pose per tick
        stamp = _stamp(t)
        self.pose.log(PoseInFrame(timestamp=stamp, frame_id=WORLD, pose=pose), log_time=_ns(t))
        if odom:
            self.odometry.log(PoseInFrame(timestamp=stamp, frame_id=WORLD, pose=_pose(*odom)),
                              log_time=_ns(t))

    def _log_camera(self, rec: dict[str, Any], image: np.ndarray | None) -> None:
        line = rec.get("line")
        t = float(rec["t"])
        if line is None or (line.get("stamp") == self._line_stamp and image is None):
            return  # no observation, or the one already logged
        self._line_stamp = line.get("stamp")
        shot = max(0.0, float(line["stamp"])) if line.get("stamp") is not None else t
        stamp = _stamp(shot)
        if image is not None:
            ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 85])
            if ok:
                self.image.log(CompressedImage(timestamp=stamp, frame_id=CAMERA,
                                               data=jpeg.tobytes(), format="jpeg"),
                               log_time=_ns(t))
        pts = [Point2(x=float(u), y=float(v)) for u, v in line.get("points_px") or []]
        colour = Color(r=1.0, g=0.3, b=0.0, a=1.0) if line.get("lost") else \
            Color(r=0.1, g=0.9, b=0.2, a=1.0)
        self.line.log(ImageAnnotations(
            timestamp=stamp,
            points=[PointsAnnotation(timestamp=stamp, type=PointsAnnotationType.LineStrip,
                                     points=pts, outline_color=colour, thickness=2.0)]
            if len(pts) >= 2 else [],
            circles=[CircleAnnotation(timestamp=stamp, position=p, diameter=6.0,
                                      thickness=2.0, outline_color=colour) for p in pts]),
            log_time=_ns(t))

    def _log_events(self, rec: dict[str, Any], t: float) -> None:

        levels = {"info": LogLevel.Info, "warning": LogLevel.Warning, "error": LogLevel.Error}
        for ev in rec.get("events") or []:
            if not isinstance(ev, dict) or "event" not in ev:
                continue
            self.events.log(Log(timestamp=_stamp(t), level=levels[event_level(ev["event"])],
                                message=event_text(ev), name="gridbt"), log_time=_ns(t))

    # ----- the map ----------------------------------------------------------------------
    def _log_grid(self, t: float) -> None:
        if self.map is None:
            return
        active = tuple(i for i, ob in enumerate(self.map.get("obstacles") or [])
                       if ob.get("appear_s", 0.0) <= t
                       and (ob.get("leave_s") is None or t < ob["leave_s"]))
        key = (len(self.routes), json.dumps(self.blocked), active)
        if key == self._scene_key:
            return
        self._scene_key = key
        self.grid.log(scene(self.map, self.routes, self.blocked or [], active, t,
                            route_states(self.replanned)), log_time=_ns(t))


def scene(m: dict[str, Any], routes: list[list[str]], blocked: list[list[str]],
          active: tuple[int, ...], t: float, states: list[str]) -> Any:
    """The /grid SceneUpdate: tape, nodes, routes, blocked edges, the obstacles on the floor;
    `states` says per route how to draw it (`route_states`: current, abandoned or done)."""
    nodes = m["nodes"]

    def p3(name: str, z: float = 0.0) -> Any:
        x, y = nodes[name]
        return Point3(x=x / 1000.0, y=y / 1000.0, z=z)

    def lines(pairs: list[list[str]], z: float) -> list[Any]:
        return [p3(n, z) for a, b in pairs for n in (a, b)]

    stamp = _stamp(t)
    tape = LinePrimitive(type=LinePrimitiveLineType.LineList, thickness=0.019,
                         points=lines(m["edges"], 0.0), color=Color(r=0.84, g=0.15, b=0.16, a=0.8))
    labels = [TextPrimitive(pose=_pose(x + 60.0, y + 60.0, 0.0, 0.05), billboard=True,
                            font_size=0.12, text=name, color=Color(r=0.1, g=0.1, b=0.1, a=1.0))
              for name, (x, y) in nodes.items()]
    route_lines = []
    colours = {"current": Color(r=0.12, g=0.47, b=0.71, a=0.6),
               "abandoned": Color(r=1.0, g=0.5, b=0.05, a=0.8),
               "done": Color(r=0.12, g=0.47, b=0.71, a=0.3)}
    for route, state in zip(routes, states, strict=True):
        if len(route) < 2:
            continue
        last = state == "current"
        route_lines.append(LinePrimitive(
            type=LinePrimitiveLineType.LineStrip, thickness=0.06 if last else 0.03,
            points=[p3(n, 0.01 if last else 0.005) for n in route], color=colours[state]))
    cubes, cylinders = [], []
    for i in active:
        ob = m["obstacles"][i]
        cx, cy = ob["center_mm"]
        grey = Color(r=0.45, g=0.45, b=0.45, a=0.9)
        if ob["shape"] == "box":
            w, h = ob["size_mm"]
            cubes.append(CubePrimitive(pose=_pose(cx, cy, 0.0, 0.15),
                                       size=Vector3(x=w / 1000.0, y=h / 1000.0, z=0.3),
                                       color=grey))
        else:
            d = 2.0 * ob["radius_mm"] / 1000.0
            cylinders.append(CylinderPrimitive(pose=_pose(cx, cy, 0.0, 0.15),
                                               size=Vector3(x=d, y=d, z=0.3), bottom_scale=1.0,
                                               top_scale=1.0, color=grey))

    def entity(eid: str, **prims: Any) -> Any:
        return SceneEntity(timestamp=stamp, frame_id=WORLD, id=eid, **prims)

    return SceneUpdate(entities=[
        entity("tape", lines=[tape]),
        entity("nodes", texts=labels),
        entity("routes", lines=route_lines),
        entity("blocked", lines=[LinePrimitive(type=LinePrimitiveLineType.LineList,
                                               thickness=0.04, points=lines(blocked, 0.02),
                                               color=Color(r=0.0, g=0.0, b=0.0, a=1.0))]
               if blocked else []),
        entity("obstacles", cubes=cubes, cylinders=cylinders),
    ])


class RunRecorder:
    """A tick observer: each tick's record (and the frame the detector saw) to the sinks."""

    def __init__(self, sinks: Sinks) -> None:
        self.sinks = sinks
        self.recorder = Recorder(sinks.context)
        self._obs: Any = None

    def __call__(self, rec: TickRecord) -> None:
        if self.sinks.failed and self.sinks.server is None:
            return
        image = None
        obs = rec.line
        if obs is not None and obs is not self._obs:
            self._obs = obs
            frame = rec.frame
            if frame is not None and obs.stamp == frame.stamp:
                image = frame.image
        self.recorder.record(dict(rec.trace), image)

    def close(self) -> None:
        """Finish the file and stop the server (a run that never ticked leaves no file)."""
        self.sinks.close(keep=self.recorder.records > 0)


def _suppress_os() -> Any:
    import contextlib

    return contextlib.suppress(OSError)


def open_recorder(mcap: str | None, listen: str | None) -> RunRecorder:
    """The recorder `gridbt run --mcap/--foxglove` asked for; says where it serves."""
    where = None if listen is None else parse_listen(listen)
    sinks = Sinks(mcap, where)
    if where is not None:
        print(f"gridbt: Foxglove live view on {sinks.url} (Foxglove: Open connection → "
              "Foxglove WebSocket)", file=sys.stderr, flush=True)
    return RunRecorder(sinks)


def trace_to_mcap(run: Any, path: str | Path) -> int:
    """Write a recorded trace (a ReplayRun) as MCAP; returns the number of ticks written."""
    sinks = Sinks(path, None, flag="--mcap")
    recorder = Recorder(sinks.context)
    try:
        first = True
        for tick in run.ticks:
            rec = tick.record
            if first and "map" not in rec:
                rec = {**rec, "map": run.map}  # an older trace: the map came from --mission
            first = False
            recorder.record(rec)
    finally:
        sinks.close()
    return recorder.records
