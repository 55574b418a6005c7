"""The local control channel: `gridbt run` listens on a Unix socket, `gridbt ctl` talks to it.

A request is one line of JSON, at most `MAX_REQUEST` bytes, one per connection:
`{"cmd": "pause" | "resume" | "quit" | "status"}`. The answer is one line of JSON:
`{"ok": true, "cmd": ...}`, for `status` with the run's state (the keys of `STATUS_KEYS`),
or `{"ok": false, "error": "..."}`. Anything else (not JSON, not an object, an unknown
command or key, too long, nothing within a second, another user) is refused with such an
answer, and logged (a line on stderr, a `control refused` event in the trace); the run
goes on.

Only the user who started the run can connect: the socket is created with mode 0600 (in a
private 0700 folder by default) and, on Linux, a peer of another uid is refused. The
socket is removed when the run ends.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import socket
import stat
import struct
import sys
import tempfile
import threading
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from gridbt.errors import InputError

if TYPE_CHECKING:  # (`gridbt ctl` and `gridbt plan` load no py_trees)
    from gridbt.bt.context import Operator
    from gridbt.executive.loop import Executive

#: Longest request line, bytes.
MAX_REQUEST = 1024
#: How long a client has to send its request, s.
REQUEST_TIMEOUT_S = 1.0
COMMANDS = ("pause", "resume", "quit", "status")
#: What `status` answers besides ok and cmd.
STATUS_KEYS = ("state", "active", "last_node", "next_node", "edge", "time_s", "battery_v",
               "replans")
#: A Unix socket path is at most this many bytes (sun_path is 108 with its NUL).
MAX_PATH_BYTES = 107


def status_of(ex: Executive) -> dict[str, Any]:
    """The run's state for `status`: running, paused or finished; the active behaviour;
    the last node reached, the next one and the edge being driven; mission time, battery
    and re-plans. Read on the executive's thread, after a tick."""
    from gridbt.bt.context import REPLANS
    from gridbt.bt.skills.follow_line import FollowLine

    nav = ex.nav
    next_node = nav.edge[1] if nav.edge is not None else None
    if next_node is None:
        for step in ex.mtree.route.children:
            if isinstance(step, FollowLine) and step.index not in nav.done:
                next_node = step.edge[1]
                break
    state = "finished" if ex.finished else (
        "paused" if ex.context.operator.paused else "running")
    sensors = ex.sensors
    return {
        "state": state,
        "active": None if ex.finished else ex.active_name(),
        "last_node": nav.node,
        "next_node": next_node,
        "edge": list(nav.edge) if nav.edge is not None else None,
        "time_s": round(ex.context.clock.now() - ex.start_time, 2),
        "battery_v": None if sensors is None else round(float(sensors.battery_v), 2),
        "replans": int(ex.bb.get(REPLANS)),
    }


def _peer_uid(conn: socket.socket) -> int | None:
    """The connecting process's uid (Linux), or None where it cannot be told."""
    so_peercred = getattr(socket, "SO_PEERCRED", None)
    if so_peercred is None:
        return None
    try:
        raw = conn.getsockopt(socket.SOL_SOCKET, so_peercred, struct.calcsize("3i"))
    except OSError:
        return None
    _, uid, _ = struct.unpack("3i", raw)
    return int(uid)


def check_path(path: str) -> str:
    """The absolute socket path for `--control PATH`, or an InputError (exit 2) saying why
    it cannot be used: its folder missing or not writable, too long, taken."""
    full = os.path.abspath(path)
    folder = os.path.dirname(full)
    if len(os.fsencode(full)) > MAX_PATH_BYTES:
        raise InputError(f"--control {path}: a socket path has at most {MAX_PATH_BYTES} bytes "
                         f"(this one {len(os.fsencode(full))})")
    if not os.path.isdir(folder):
        raise InputError(f"--control {path}: folder {os.path.dirname(path) or '.'} "
                         "does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"--control {path}: folder {os.path.dirname(path) or '.'} "
                         "is not writable")
    try:
        mode = os.lstat(full).st_mode
    except FileNotFoundError:
        return full
    if not stat.S_ISSOCK(mode):
        raise InputError(f"--control {path}: exists and is not a socket")
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        probe.connect(full)
    except OSError:
        os.unlink(full)  # a socket left by a run that was killed
        return full
    finally:
        probe.close()
    raise InputError(f"--control {path}: another run is listening on it")


class ControlServer:
    """The run's side of the channel: a listening socket, a thread that answers requests,
    and a tick observer that keeps the status current.

    `open()` (before anything moves) binds the socket: at `path`, or in a private
    temporary folder; `start()` serves; `close()` stops and removes the socket.
    """

    def __init__(self, operator: Operator, path: str | None = None) -> None:
        self.operator = operator
        self.requested = path
        self.path: str | None = None
        self.refused: list[str] = []     # why each refused request was refused
        self.served = 0
        self._own_dir: str | None = None
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._status: dict[str, Any] = {k: None for k in STATUS_KEYS} | {"state": "starting"}
        self._ex: Executive | None = None
        self._pending: list[tuple[str, dict[str, Any]]] = []

    # ----- life cycle -------------------------------------------------------------------
    def open(self) -> str:
        """Bind the socket (mode 0600 from the start); its path."""
        if self.requested is not None:
            full = check_path(self.requested)
        else:
            self._own_dir = tempfile.mkdtemp(prefix="gridbt-")  # mode 0700
            full = os.path.join(self._own_dir, "control.sock")
            if len(os.fsencode(full)) > MAX_PATH_BYTES:
                raise InputError(f"the temporary folder's path is too long for a socket "
                                 f"({full}); give --control PATH")
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        old = os.umask(0o177)  # the socket file is created 0600: no moment with more
        try:
            sock.bind(full)
        except OSError as exc:
            sock.close()
            raise InputError(f"--control {self.requested or full}: cannot listen: "
                             f"{exc.strerror or exc}") from None
        finally:
            os.umask(old)
        os.chmod(full, 0o600)
        sock.listen(8)
        sock.setblocking(False)
        self._sock, self.path = sock, full
        return full

    def start(self) -> None:
        """Answer requests in a background thread."""
        if self._sock is None:
            self.open()
        self._thread = threading.Thread(target=self._serve, name="control", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop serving and remove the socket (and the private folder)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        if self.path is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)
        if self._own_dir is not None:
            with contextlib.suppress(OSError):
                os.rmdir(self._own_dir)

    def __enter__(self) -> ControlServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----- the tick observer --------------------------------------------------------------
    def __call__(self, ex: Executive) -> None:
        status = status_of(ex)
        with self._lock:
            self._status = status
            first, self._ex = self._ex is None, ex
            pending, self._pending = self._pending, []
        if first:
            for kind, data in pending:
                ex.post_event(kind, **data)

    def status(self) -> dict[str, Any]:
        """The status after the last tick."""
        with self._lock:
            return dict(self._status)

    def _event(self, kind: str, **data: Any) -> None:
        with self._lock:
            ex = self._ex
            if ex is None:
                self._pending.append((kind, data))
        if ex is not None:
            ex.post_event(kind, **data)

    # ----- serving ----------------------------------------------------------------------
    def _serve(self) -> None:
        assert self._sock is not None
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._sock], [], [], 0.1)
            except (OSError, ValueError):
                return
            if not ready:
                continue
            try:
                conn, _ = self._sock.accept()
            except (BlockingIOError, OSError):
                continue
            with conn:
                try:
                    self._handle(conn)
                except Exception as exc:  # noqa: BLE001 - one bad client, never the run
                    self._refuse(conn, f"{type(exc).__name__}: {exc}")

    def _handle(self, conn: socket.socket) -> None:
        conn.setblocking(True)
        conn.settimeout(REQUEST_TIMEOUT_S)
        uid = _peer_uid(conn)
        if uid is not None and uid != os.getuid():
            self._refuse(conn, f"a process of uid {uid} (the run is uid {os.getuid()})")
            return
        buf = b""
        try:
            while b"\n" not in buf and len(buf) <= MAX_REQUEST:
                chunk = conn.recv(MAX_REQUEST + 1 - len(buf))
                if not chunk:
                    break
                buf += chunk
        except TimeoutError:
            if not buf:
                self._refuse(conn, f"no request within {REQUEST_TIMEOUT_S:g} s")
                return
        line, newline, _ = buf.partition(b"\n")
        if not newline and len(buf) > MAX_REQUEST:
            self._refuse(conn, f"a request longer than {MAX_REQUEST} bytes")
            return
        cmd, why = parse_request(line)
        if cmd is None:
            self._refuse(conn, why)
            return
        self.served += 1
        if cmd == "status":
            reply: dict[str, Any] = {"ok": True, "cmd": cmd, **self.status()}
        else:
            getattr(self.operator, cmd)()
            self._event("control", cmd=cmd)
            reply = {"ok": True, "cmd": cmd}
        _send(conn, reply)

    def _refuse(self, conn: socket.socket, why: str) -> None:
        self.refused.append(why)
        print(f"gridbt: control: refused a request: {why}", file=sys.stderr, flush=True)
        self._event("control refused", error=why)
        with contextlib.suppress(OSError):
            _send(conn, {"ok": False, "error": why})


def parse_request(line: bytes) -> tuple[str | None, str]:
    """(command, "") for a well-formed request line, else (None, why not)."""
    try:
        text = line.decode("utf-8")
    except UnicodeDecodeError:
        return None, "not UTF-8"
    try:
        obj = json.loads(text)
    except (ValueError, RecursionError):
        return None, "not JSON"
    if not isinstance(obj, dict):
        return None, 'not a JSON object (send {"cmd": "status"})'
    extra = sorted(str(k) for k in obj if k != "cmd")
    if extra:
        return None, f"unknown key {extra[0][:40]!r} (a request has only cmd)"
    cmd = obj.get("cmd")
    if cmd not in COMMANDS:
        return None, f"unknown command {str(cmd)[:40]!r} (commands: {', '.join(COMMANDS)})"
    return str(cmd), ""


def _send(conn: socket.socket, obj: dict[str, Any]) -> None:
    conn.sendall((json.dumps(obj) + "\n").encode())


# ----- the client: `gridbt ctl` ----------------------------------------------------------------
def request(path: str, cmd: str, timeout_s: float = 3.0) -> dict[str, Any]:
    """Send one command to the run listening on `path`; its answer. InputError when no
    run listens there or it cannot be reached."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.settimeout(timeout_s)
    try:
        try:
            sock.connect(path)
        except (FileNotFoundError, ConnectionRefusedError):
            raise InputError(f"{path}: no run is listening there") from None
        except PermissionError:
            raise InputError(f"{path}: permission denied (the run belongs to another user)") \
                from None
        except OSError as exc:
            raise InputError(f"{path}: cannot connect: {exc.strerror or exc}") from None
        sock.sendall((json.dumps({"cmd": cmd}) + "\n").encode())
        data = b""
        with contextlib.suppress(TimeoutError):
            while b"\n" not in data and len(data) < 65536:
                chunk = sock.recv(4096)
                if not chunk:
                    break
                data += chunk
    finally:
        sock.close()
    try:
        reply = json.loads(data.partition(b"\n")[0] or b"null")
    except ValueError:
        reply = None
    if not isinstance(reply, dict):
        raise InputError(f"{path}: no answer from the run")
    return reply


def describe_status(s: dict[str, Any]) -> str:
    """One line for a person: `running: Follow line D→G, D→G (last D, next G), 12.3 s,
    battery 24.4 V, 0 re-plans`; what is not known yet (before the first tick) is `-`, never
    Python's None: `starting: -, last -, next -`."""
    edge, last, nxt = s.get("edge"), s.get("last_node"), s.get("next_node") or "-"
    where = (f"{edge[0]}→{edge[1]} (last {last or '-'}, next {nxt})" if edge
             else f"at {last} (last {last}, next {nxt})" if last else f"last -, next {nxt}")
    parts = [f"{s.get('state') or '-'}: {s.get('active') or '-'}", where]
    if s.get("time_s") is not None:
        parts.append(f"{s['time_s']:.1f} s")
    if s.get("battery_v") is not None:
        parts.append(f"battery {s['battery_v']:.1f} V")
    if s.get("replans") is not None:
        parts.append(f"{s['replans']} re-plan{'' if s['replans'] == 1 else 's'}")
    return ", ".join(parts)


@contextlib.contextmanager
def serving(operator: Operator, path: str | None) -> Iterator[ControlServer]:
    """A started ControlServer, closed (socket removed) on the way out."""
    server = ControlServer(operator, path)
    server.start()
    try:
        yield server
    finally:
        server.close()


__all__ = ["COMMANDS", "ControlServer", "check_path", "describe_status", "parse_request",
           "request", "serving", "status_of"]
