"""`gridbt run --groot [HOST:]PORT`: Groot2's live monitor protocol over ZMQ.

Written from BT.CPP's `include/behaviortree_cpp/loggers/groot2_protocol.h` and
`src/loggers/groot2_publisher.cpp`. Groot2 is the client; it sends multipart requests to
a REP socket on PORT (it also connects a SUB socket to PORT+1, where BT.CPP publishes
breakpoint notices; gridbt binds it and publishes nothing). Every request's first part
is 6 bytes, every reply's first part 22 (little-endian):

    request:  0 protocol (2) | 1 type (ASCII letter) | 2-5 request id (uint32)
    reply:    the same 6 bytes (protocol set to 2) | 6-21 the tree's id (16 bytes, a
              random UUID; it changes when the tree changes shape, and Groot2 then asks
              for the tree again)

Served: 'T' FULLTREE (part 2: the tree's XML with `_uid`s), 'S' STATUS (part 2: 3 bytes
per node in uid order, uid uint16 then status; an IDLE node that was X before is
10 + X, as BT.CPP's publisher writes it), 'B' BLACKBOARD (part 2 of the request: tree
ids separated by `;`; reply: MessagePack of {tree id: {key: value}}; the first request
starts the copying, so its reply is empty), 'D' HOOKS_DUMP
(`[]`), 'A'/'X' (no hooks to remove or disable: acknowledged), 'r' TOGGLE_RECORDING and
't' GET_TRANSITIONS (9 bytes each, as in a .btlog). Not served: breakpoints and
node substitution ('I', 'R', 'U'), answered like BT.CPP answers a request it cannot
honour: a two-part reply "error", reason.

The statuses are py_trees', as they stand after each tick (a node py_trees stopped shows
as Groot2's "idle after X"). Nothing here runs in the tick but `Snapshotter.__call__`,
a tick observer: it reads every node's status into a ready-made byte string (and, only
while Groot2 asks for blackboards and at most every 0.1 s, copies the blackboard's
values one level deep); the server thread answers from the last snapshot (turning the
copy into JSON itself) and never touches the tree.
"""

from __future__ import annotations

import dataclasses
import struct
import threading
import time
import uuid
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import py_trees

from gridbt.errors import InputError
from gridbt.telemetry.groot.model import STATUS_CODE, from_behaviour
from gridbt.telemetry.groot.xml import tree_xml

if TYPE_CHECKING:
    from gridbt.executive.record import TickRecord

PROTOCOL = 2
REQUEST_HEADER = 6
#: seconds a BLACKBOARD request keeps the blackboard being copied
BB_INTEREST_S = 5.0
#: at most one blackboard copy per this many seconds (Groot2 asks a few times a second)
BB_EVERY_S = 0.1


@dataclass(frozen=True)
class Snapshot:
    """What the server answers from: taken in the tick, read by the server thread."""

    tree_id: bytes                    # 16 bytes
    xml: str
    status: bytes                     # 3 bytes per node
    blackboard: dict[str, Any] | None = None
    nodes: int = 0


@dataclass
class _Recording:
    on: bool = False
    first_usec: int = 0
    transitions: list[bytes] = field(default_factory=list)


class Snapshotter:
    """The tick observer half: turns the live tree into a `Snapshot` after each tick."""

    #: the one BehaviorTree's ID (Groot2 names it in BLACKBOARD requests)
    _tree_id_name = "MainTree"

    def __init__(self) -> None:
        self.snapshot: Snapshot | None = None
        self.bb_until = 0.0                     # monotonic time the blackboard is wanted till
        self.recording = _Recording()
        self._nodes: list[py_trees.behaviour.Behaviour] = []
        self._uid_bytes: list[bytes] = []
        self._last: list[int] = []
        self._tree_id = b""
        self._xml = ""
        self._bb_at = 0.0
        self._lock = threading.Lock()           # guards `recording` only

    def __call__(self, record: TickRecord) -> None:
        rec = record.trace
        root = record.tree
        if not self._nodes or "tree_added" in rec or "tree_removed" in rec or "tree" in rec:
            self._reshape(root)
        codes = []
        for i, node in enumerate(self._nodes):
            code = STATUS_CODE[node.status.name]
            last = self._last[i]
            if code == 0 and last != 0:
                code = last if last > 10 else 10 + last
            codes.append(code)
        if self.recording.on:
            self._record(codes)
        self._last = codes
        status = b"".join(u + bytes((c,)) for u, c in zip(self._uid_bytes, codes))
        bb = self.snapshot.blackboard if self.snapshot is not None else None
        now = time.monotonic()
        if now < self.bb_until and now >= self._bb_at + BB_EVERY_S:
            bb, self._bb_at = blackboard_copy(), now
        self.snapshot = Snapshot(self._tree_id, self._xml, status, bb, len(self._nodes))

    def _reshape(self, root: py_trees.behaviour.Behaviour) -> None:
        tree = from_behaviour(root, self._tree_id_name)
        by_key = {n.id: n for n in root.iterate()}
        self._nodes = [by_key[n.key] for n in tree.nodes]
        self._uid_bytes = [struct.pack("<H", n.uid) for n in tree.nodes]
        self._last = [0] * len(self._nodes)
        self._xml = tree_xml(tree)
        self._tree_id = uuid.uuid4().bytes

    def _record(self, codes: list[int]) -> None:
        usec = int(time.time() * 1e6) - self.recording.first_usec
        with self._lock:
            out = self.recording.transitions
            for i, code in enumerate(codes):
                if code != self._last[i] and not (code > 10 and self._last[i] > 10):
                    status = 0 if code > 10 else code
                    out.append((usec & 0xFFFF_FFFF_FFFF).to_bytes(6, "little")
                               + self._uid_bytes[i] + bytes((status,)))
            del out[:-1000]                     # BT.CPP keeps the last 1000


def blackboard_copy() -> dict[str, Any]:
    """The py_trees blackboard as it stands (in the tick): every key's value copied one
    level deep (a dataclass, list or dict the next tick changes in place keeps this
    tick's fields), so the server thread can turn it into JSON later (`blackboard_json`)."""
    out: dict[str, Any] = {}
    for key, value in list(py_trees.blackboard.Blackboard.storage.items()):
        if isinstance(value, (list, dict, set)):
            value = value.copy()
        elif (dataclasses.is_dataclass(value) and not isinstance(value, type)
              and not value.__dataclass_params__.frozen  # type: ignore[attr-defined]
              and hasattr(value, "__dict__")):
            new = object.__new__(type(value))    # a frozen one is kept as it is
            new.__dict__.update(value.__dict__)
            value = new
        out[key.lstrip("/")] = value
    return out


def blackboard_json(values: dict[str, Any]) -> dict[str, Any]:
    """A blackboard copy as BT.CPP's `ExportBlackboardToJSON` would give it: key -> a JSON
    value (dataclasses as objects, arrays such as the camera image by their shape,
    anything else JSON cannot hold as its text)."""
    return {key: _plain(value) for key, value in values.items()}


def _plain(value: Any, depth: int = 0) -> Any:
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if depth > 4:
        return str(value)
    if hasattr(value, "shape") and hasattr(value, "dtype"):          # numpy, no copy
        return f"<array {'x'.join(str(n) for n in value.shape)} {value.dtype}>"
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name), depth + 1)
                for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): _plain(v, depth + 1) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        return [_plain(v, depth + 1) for v in value]
    if hasattr(value, "name") and hasattr(value, "value"):            # an Enum
        return str(value.name)
    return str(value)


class GrootServer(Snapshotter):
    """A tick observer with a ZMQ REP server on its own thread (module doc)."""

    def __init__(self, host: str, port: int) -> None:
        import zmq

        super().__init__()
        self._zmq = zmq
        self.context = zmq.Context()
        self.server = self.context.socket(zmq.REP)
        self.publisher = self.context.socket(zmq.PUB)
        for sock in (self.server, self.publisher):
            sock.setsockopt(zmq.LINGER, 0)
        self.host = host
        self.port = self._bind(host, port)
        self.address = f"{host}:{self.port}"
        self._stop = threading.Event()
        self._bb_json: tuple[dict[str, Any] | None, dict[str, Any]] | None = None
        self._thread = threading.Thread(target=self._serve, name="groot2", daemon=True)
        self._thread.start()

    def _bind(self, host: str, port: int) -> int:
        """Bind REP on `port` and PUB on `port + 1` (port 0: the first free pair)."""
        zmq = self._zmq
        tries = range(port, port + 1) if port else range(20000, 40000, 2)
        for p in tries:
            try:
                self.server.bind(f"tcp://{host}:{p}")
            except zmq.ZMQError as exc:
                if port:
                    self.close()
                    raise InputError(f"--groot {host}:{port}: cannot listen: {exc}") from None
                continue
            try:
                self.publisher.bind(f"tcp://{host}:{p + 1}")
                return p
            except zmq.ZMQError as exc:
                self.server.unbind(f"tcp://{host}:{p}")
                if port:
                    self.close()
                    raise InputError(f"--groot {host}:{port}: cannot listen on {p + 1} "
                                     f"(Groot2's second port): {exc}") from None
        self.close()
        raise InputError("--groot 0: no free pair of ports")

    def _serve(self) -> None:
        zmq = self._zmq
        poller = zmq.Poller()
        poller.register(self.server, zmq.POLLIN)
        while not self._stop.is_set():
            try:
                if not poller.poll(100):
                    continue
                parts = self.server.recv_multipart()
                self.server.send_multipart(self.answer(parts))
            except zmq.ZMQError:
                if self._stop.is_set():
                    return
                time.sleep(0.01)

    def answer(self, parts: list[bytes]) -> list[bytes]:
        """The reply to one request (module doc)."""
        head = parts[0] if parts else b""
        if len(head) != REQUEST_HEADER:
            return [b"error", b"wrong request header"]
        kind = chr(head[1])
        snap = self.snapshot
        if snap is None:
            return [b"error", b"the mission has not ticked yet"]
        reply = [bytes((PROTOCOL,)) + head[1:6] + snap.tree_id]
        if kind == "T":
            return reply + [snap.xml.encode("utf-8")]
        if kind == "S":
            return reply + [snap.status]
        if kind == "B":
            return self._blackboard(parts, reply, snap)
        if kind == "D":
            return reply + [b"[]"]
        if kind in "AX":
            return reply
        if kind == "r":
            return self._toggle(parts, reply)
        if kind == "t":
            with self._lock:
                out = b"".join(self.recording.transitions)
                self.recording.transitions = []
            return reply + [out]
        if kind in "IRU":
            return [b"error", b"gridbt does not serve breakpoints or node substitution"]
        return [b"error", b"Request not recognized"]

    def _blackboard(self, parts: list[bytes], reply: list[bytes], snap: Snapshot) -> list[bytes]:
        import msgpack

        if len(parts) != 2:
            return [b"error", b"must be 2 parts message"]
        self.bb_until = time.monotonic() + BB_INTEREST_S
        # copied in a tick from the next one on; turned into JSON here, off the tick
        # (once per copy: Groot2 asks again before the next one)
        cached = self._bb_json
        if cached is None or cached[0] is not snap.blackboard:
            cached = self._bb_json = (snap.blackboard, blackboard_json(snap.blackboard or {}))
        bb = cached[1]
        names = parts[1].decode("utf-8", "replace").split(";")
        out = {name: bb for name in names if name == self._tree_id_name}  # others: none
        return reply + [msgpack.packb(out)]

    def _toggle(self, parts: list[bytes], reply: list[bytes]) -> list[bytes]:
        if len(parts) != 2:
            return [b"error", b"must be 2 parts message"]
        cmd = parts[1].decode("ascii", "replace")
        with self._lock:
            if cmd == "start":
                self.recording = _Recording(True, int(time.time() * 1e6))
                return reply + [str(self.recording.first_usec).encode()]
            if cmd == "stop":
                self.recording.on = False
        return reply

    def close(self) -> None:
        """Stop the thread, close the sockets (the run's end)."""
        self._stop.set()
        thread = getattr(self, "_thread", None)
        if thread is not None and thread.is_alive():
            thread.join(2.0)
        self.server.close(0)
        self.publisher.close(0)
        self.context.term()


def open_groot(text: str) -> GrootServer:
    """`--groot [HOST:]PORT` -> a listening server; one clear line when it cannot."""
    from gridbt.telemetry.recording import parse_listen

    try:
        import msgpack  # noqa: F401
        import zmq  # noqa: F401
    except ImportError:
        raise InputError("--groot needs pyzmq and msgpack: pip install 'gridbt[groot]'") from None
    try:
        host, port = parse_listen(text)
    except InputError as exc:
        raise InputError(str(exc).replace("--foxglove", "--groot", 1)) from None
    if port == 65535:
        raise InputError(f"--groot {text}: Groot2 also needs PORT+1; use a port below 65535")
    return GrootServer(host, port)
