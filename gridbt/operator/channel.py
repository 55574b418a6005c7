"""The local control channel: `gridbt run` listens on a Unix socket, `gridbt ctl` talks to it.

A request is one line of JSON, at most `MAX_REQUEST` bytes, one per connection, sent whole
within `REQUEST_TIMEOUT_S` of connecting (a client trickling bytes is cut off then, not
at each byte):
`{"cmd": "pause" | "resume" | "quit" | "status"}`. The answer is one line of JSON:
`{"ok": true, "cmd": ...}`, for `status` with the run's state (the keys of `STATUS_KEYS`),
or `{"ok": false, "error": "..."}`. Anything else (not JSON, not an object, an unknown
command or key, too long, nothing within a second, another user) is refused with such an
answer, and logged (a line on stderr, a `control refused` event in the trace); the run
goes on.

Connections are served together (one selector loop, no thread per client): idle or
trickling clients cannot keep `quit` waiting; at most `MAX_CLIENTS` are open at once and a
new one pushes out the oldest, so the newest request always gets in.

Only the user who started the run can connect: the socket is created with mode 0600 (in a
private 0700 folder by default) and, on Linux, a peer of another uid is refused. A path
where a socket of another user lies is refused (exit 2, naming the owner), live or stale:
gridbt only removes sockets it owns, and removes its own when the run ends.

`gridbt ctl` takes the run's answer as untrusted too (`check_answer`): every key it
shows has its type, or the answer is one error line (exit 2).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import selectors
import socket
import stat
import struct
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from gridbt.errors import InputError

if TYPE_CHECKING:  # (`gridbt ctl` and `gridbt plan` load no py_trees)
    from gridbt.bt.context import Operator
    from gridbt.executive.record import TickRecord

#: Longest request line, bytes.
MAX_REQUEST = 1024
#: How long a client has, from connecting, to send its whole request, s.
REQUEST_TIMEOUT_S = 1.0
#: Most connections open at once (a new one beyond them closes the oldest).
MAX_CLIENTS = 16
#: Connections the kernel queues before they are accepted.
BACKLOG = 64
COMMANDS = ("pause", "resume", "quit", "status")
#: What `status` answers besides ok and cmd.
STATUS_KEYS = ("state", "active", "last_node", "next_node", "edge", "time_s", "battery_v",
               "replans")
#: A Unix socket path is at most this many bytes (sun_path is 108 with its NUL).
MAX_PATH_BYTES = 107


def status_of(rec: TickRecord) -> dict[str, Any]:
    """The run's state for `status`, from a tick's record: running, paused or finished;
    the active behaviour; the last node reached, the next one and the edge being driven;
    mission time, battery and re-plans."""
    state = "finished" if rec.ended else ("paused" if rec.paused else "running")
    sensors = rec.sensors
    return {
        "state": state,
        "active": None if rec.ended else rec.active,
        "last_node": rec.node,
        "next_node": rec.progress.next_node,
        "edge": list(rec.edge) if rec.edge is not None else None,
        "time_s": round(rec.t, 2),
        "battery_v": None if sensors is None else round(float(sensors.battery_v), 2),
        "replans": rec.replans,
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
        st = os.lstat(full)
    except FileNotFoundError:
        return full
    if not stat.S_ISSOCK(st.st_mode):
        raise InputError(f"--control {path}: exists and is not a socket")
    if st.st_uid != _my_uid():
        # never ours to remove, live or stale (and in a sticky folder we could not)
        raise InputError(f"--control {path}: a socket of {_user(st.st_uid)} is there "
                         f"(another user's run, or one it left); choose another path")
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        probe.connect(full)
    except ConnectionRefusedError:  # nobody listens: a socket left by a run that was killed
        try:
            os.unlink(full)
        except OSError as exc:
            raise InputError(f"--control {path}: a socket left by an earlier run cannot be "
                             f"removed: {exc.strerror or exc}") from None
        return full
    except OSError as exc:
        raise InputError(f"--control {path}: a socket is there and cannot be probed "
                         f"({exc.strerror or exc}); choose another path") from None
    finally:
        probe.close()
    raise InputError(f"--control {path}: another run is listening on it")


def _my_uid() -> int:
    """The uid whose sockets this process may remove."""
    return os.geteuid()


def _user(uid: int) -> str:
    """`user NAME (uid N)`, or `uid N` where the name is not known."""
    try:
        import pwd

        return f"user {pwd.getpwuid(uid).pw_name} (uid {uid})"
    except (ImportError, KeyError):
        return f"uid {uid}"


class _Client:
    """One connection being served: what it sent so far and when its time is up."""

    def __init__(self, conn: socket.socket, deadline: float) -> None:
        self.conn = conn
        self.buf = b""
        self.deadline = deadline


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
        self._bound: tuple[int, int] | None = None  # (device, inode) of the socket we made
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._status: dict[str, Any] = {k: None for k in STATUS_KEYS} | {"state": "starting"}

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
        st = os.lstat(full)
        self._bound = (st.st_dev, st.st_ino)
        sock.listen(BACKLOG)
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
        if self.path is not None and self._bound is not None:
            with contextlib.suppress(OSError):
                st = os.lstat(self.path)
                if (st.st_dev, st.st_ino) == self._bound:  # still the socket we made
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
    def __call__(self, rec: TickRecord) -> None:
        status = status_of(rec)
        with self._lock:
            self._status = status

    def status(self) -> dict[str, Any]:
        """The status after the last tick."""
        with self._lock:
            return dict(self._status)

    def _event(self, kind: str, **data: Any) -> None:
        """An event for the trace: the run's next tick takes it in (via the operator)."""
        self.operator.note(kind, **data)

    # ----- serving ----------------------------------------------------------------------
    def _serve(self) -> None:
        """Accept and read every connection in one selector loop; a request is answered as
        soon as its line is in, whatever the other clients do."""
        assert self._sock is not None
        clock = time.monotonic
        sel = selectors.DefaultSelector()
        sel.register(self._sock, selectors.EVENT_READ, None)
        clients: dict[socket.socket, _Client] = {}  # in the order they connected
        try:
            while not self._stop.is_set():
                now = clock()
                wait = min([0.1, *(c.deadline - now for c in clients.values())])
                try:
                    events = sel.select(max(0.0, wait))
                except (OSError, ValueError):
                    return
                for key, _ in events:
                    if key.data is None:
                        self._accept(sel, clients, clock() + REQUEST_TIMEOUT_S)
                    else:
                        self._read(sel, clients, key.data)
                now = clock()
                for client in [c for c in clients.values() if c.deadline <= now]:
                    self._drop(sel, clients, client, "no request within "
                               f"{REQUEST_TIMEOUT_S:g} s" if not client.buf else
                               f"the request was not complete within {REQUEST_TIMEOUT_S:g} s")
        finally:
            for client in list(clients.values()):
                self._drop(sel, clients, client, None)
            sel.close()

    def _accept(self, sel: selectors.BaseSelector, clients: dict[socket.socket, _Client],
                deadline: float) -> None:
        assert self._sock is not None
        while True:
            try:
                conn, _ = self._sock.accept()
            except OSError:  # BlockingIOError: none left to accept
                return
            uid = _peer_uid(conn)
            if uid is not None and uid != os.getuid():
                self._answer(conn, None, f"a process of uid {uid} (the run is uid "
                                         f"{os.getuid()})")
                continue
            if len(clients) >= MAX_CLIENTS:
                oldest = next(iter(clients.values()))
                self._drop(sel, clients, oldest, f"more than {MAX_CLIENTS} connections at "
                                                 "once: the oldest is closed")
            conn.setblocking(False)
            client = _Client(conn, deadline)
            clients[conn] = client
            sel.register(conn, selectors.EVENT_READ, client)

    def _read(self, sel: selectors.BaseSelector, clients: dict[socket.socket, _Client],
              client: _Client) -> None:
        try:
            chunk = client.conn.recv(MAX_REQUEST + 1 - len(client.buf))
        except BlockingIOError:
            return
        except OSError:
            chunk = b""
        client.buf += chunk
        if chunk and b"\n" not in client.buf and len(client.buf) <= MAX_REQUEST:
            return  # more to come
        sel.unregister(client.conn)
        del clients[client.conn]
        line, newline, _ = client.buf.partition(b"\n")
        if not newline and len(client.buf) > MAX_REQUEST:
            self._answer(client.conn, None, f"a request longer than {MAX_REQUEST} bytes")
            return
        try:
            self._handle(client.conn, line)
        except Exception as exc:  # noqa: BLE001 - one bad client, never the run
            self._answer(client.conn, None, f"{type(exc).__name__}: {exc}")

    def _drop(self, sel: selectors.BaseSelector, clients: dict[socket.socket, _Client],
              client: _Client, why: str | None) -> None:
        """Stop serving a client; `why` it was refused (None: the run is closing)."""
        with contextlib.suppress(KeyError, ValueError):
            sel.unregister(client.conn)
        clients.pop(client.conn, None)
        if why is None:
            client.conn.close()
        else:
            self._answer(client.conn, None, why)

    def _handle(self, conn: socket.socket, line: bytes) -> None:
        cmd, why = parse_request(line)
        if cmd is None:
            self._answer(conn, None, why)
            return
        self.served += 1
        if cmd == "status":
            reply: dict[str, Any] = {"ok": True, "cmd": cmd, **self.status()}
        else:
            getattr(self.operator, cmd)()
            self._event("control", cmd=cmd)
            reply = {"ok": True, "cmd": cmd}
        self._answer(conn, reply, "")

    def _answer(self, conn: socket.socket, reply: dict[str, Any] | None, why: str) -> None:
        """Send the answer (or the refusal, logged) and close the connection."""
        with conn:
            if reply is None:
                self._refuse(conn, why)
                return
            with contextlib.suppress(OSError):
                conn.settimeout(0.2)  # a client that does not read its answer is left
                _send(conn, reply)

    def _refuse(self, conn: socket.socket, why: str) -> None:
        self.refused.append(why)
        print(f"gridbt: control: refused a request: {why}", file=sys.stderr, flush=True)
        self._event("control refused", error=why)
        with contextlib.suppress(OSError):
            conn.settimeout(0.2)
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
    return parse_answer(data, path)


def parse_answer(data: bytes, path: str) -> dict[str, Any]:
    """The run's answer (its first line) as checked values; InputError (exit 2) naming
    `path` when it is not an answer gridbt gives (`check_answer`)."""
    try:
        reply = json.loads(data.partition(b"\n")[0] or b"null",
                           parse_constant=lambda c: None, parse_int=_small_int)
    except (ValueError, RecursionError):
        reply = None
    if not isinstance(reply, dict):
        raise InputError(f"{path}: no answer from the run")
    why = check_answer(reply)
    if why:
        raise InputError(f"{path}: not an answer gridbt gives: {why}")
    return reply


def _small_int(text: str) -> int:
    if len(text) > 18:
        raise ValueError("a number too long")
    return int(text)


def _kind(value: Any) -> str:
    return {bool: "true/false", int: "a number", float: "a number", str: "a string",
            list: "a list", dict: "an object", type(None): "null"}.get(type(value), "?")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) \
        and math.isfinite(value)


#: What each key of an answer must be, as (test, what is expected).
_ANSWER: dict[str, tuple[Any, str]] = {
    "ok": (lambda v: isinstance(v, bool), "true or false"),
    "cmd": (lambda v: v in COMMANDS, "a command"),
    "error": (lambda v: isinstance(v, str), "a string"),
    "state": (lambda v: v in (None, "starting", "running", "paused", "finished"),
              "starting, running, paused or finished"),
    "active": (lambda v: v is None or isinstance(v, str), "a string or null"),
    "last_node": (lambda v: v is None or isinstance(v, str), "a node name or null"),
    "next_node": (lambda v: v is None or isinstance(v, str), "a node name or null"),
    "edge": (lambda v: v is None or (isinstance(v, list) and len(v) == 2
                                     and all(isinstance(n, str) for n in v)),
             "two node names or null"),
    "time_s": (lambda v: v is None or _is_number(v), "a number or null"),
    "battery_v": (lambda v: v is None or _is_number(v), "a number or null"),
    "replans": (lambda v: v is None or (isinstance(v, int) and not isinstance(v, bool)),
                "a whole number or null"),
}


def check_answer(reply: dict[str, Any]) -> str:
    """Why an answer from a run is not one gridbt gives ("" when it is): `ok` present and
    every key `gridbt ctl` shows of the type the run writes. Keys it does not know are
    left alone (a newer run may say more)."""
    if "ok" not in reply:
        return "no 'ok'"
    for key, (test, expected) in _ANSWER.items():
        if key in reply and not test(reply[key]):
            return f"{key}: expected {expected}, got {_kind(reply[key])}"
    return ""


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


__all__ = ["COMMANDS", "ControlServer", "check_answer", "check_path", "describe_status",
           "parse_answer", "parse_request", "request", "serving", "status_of"]
