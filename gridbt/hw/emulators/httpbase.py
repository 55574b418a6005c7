"""The HTTP server life cycle the loopback HTTP emulators share (the REST robot, the VAPIX
camera): a ThreadingHTTPServer on 127.0.0.1, served from a background thread, every
connection tracked so that `close()` can cut it (a stream or a held answer ends at once),
and a queue of one-shot faults.

What each emulator serves, and how, stays in its own module.
"""

from __future__ import annotations

import socket
import threading
from collections.abc import Callable, Sequence
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, ClassVar, Self


class EmulatorHandler(BaseHTTPRequestHandler):
    """HTTP/1.1 kept alive, without Nagle's delay, idle connections dropped after 5 s; each
    connection registered with `emulator` while it lasts; no log lines; a GET whose client
    went away ends the connection quietly.

    A subclass sets `emulator` and implements `_get` (and any other `do_*`).
    """

    protocol_version = "HTTP/1.1"
    timeout = 5.0
    disable_nagle_algorithm = True
    emulator: ClassVar[HttpEmulator]

    def setup(self) -> None:
        super().setup()
        emu = self.emulator
        with emu._lock:
            emu._conns.add(self.connection)
            emu.connections += 1

    def finish(self) -> None:
        emu = self.emulator
        with emu._lock:
            emu._conns.discard(self.connection)
        try:
            super().finish()
        except OSError:
            pass

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
        """Silent: tests read the emulator's `log` instead."""

    def do_GET(self) -> None:  # noqa: N802
        try:
            self._get()
        except (BrokenPipeError, ConnectionResetError):
            self.close_connection = True

    def _get(self) -> None:
        """Answer a GET."""
        raise NotImplementedError


class _QuietServer(ThreadingHTTPServer):
    """A client that went away mid-request (killed, timed out) is the client's business:
    no traceback on the emulator's terminal; anything else is reported as before."""

    def handle_error(self, request: Any, client_address: Any) -> None:
        import sys

        if isinstance(sys.exc_info()[1], ConnectionError | TimeoutError):
            return
        super().handle_error(request, client_address)


class HttpEmulator:
    """An HTTP server on 127.0.0.1 (a free port) for an emulator; `url` is where it serves.

    A subclass sets `_thread_name`, implements `_handler_class` and calls
    `super().__init__()` last in its constructor: that opens the socket, so nothing after
    it may fail and leave the socket open.
    """

    #: the serving thread's name
    _thread_name: ClassVar[str]

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._faults: list[tuple[str, int]] = []
        self._conns: set[socket.socket] = set()
        #: connections accepted so far
        self.connections = 0
        self._stopping = threading.Event()
        self._threads: list[threading.Thread] = []
        self._server = _QuietServer(("127.0.0.1", 0), self._handler_class())
        self._server.daemon_threads = True

    def _handler_class(self) -> type[EmulatorHandler]:
        """The request handler, bound to this emulator."""
        raise NotImplementedError

    def _workers(self) -> Sequence[tuple[Callable[[], None], str]]:
        """(target, thread name) of the background threads to run beside the server; each
        must end once `_stopping` is set."""
        return ()

    @property
    def url(self) -> str:
        """http://127.0.0.1:PORT"""
        return f"http://127.0.0.1:{self._server.server_address[1]}"

    # -- life cycle --
    def start(self) -> Self:
        """Serve (and run the `_workers`) in background threads; once only."""
        if not self._threads:
            for target, name in ((self._serve, self._thread_name), *self._workers()):
                t = threading.Thread(target=target, name=name, daemon=True)
                t.start()
                self._threads.append(t)
        return self

    def _serve(self) -> None:
        self._server.serve_forever(poll_interval=0.05)

    def close(self) -> None:
        """Stop serving, cut every connection (ending streams and held answers), close the
        socket and wait for the threads (idempotent)."""
        if self._stopping.is_set():
            return
        self._stopping.set()
        if self._threads:
            self._server.shutdown()
        with self._lock:
            conns = list(self._conns)
        for conn in conns:
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        self._server.server_close()
        for t in self._threads:
            t.join(timeout=2.0)

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- faults --
    def _add_faults(self, kind: str, status: int, count: int) -> None:
        """Queue `count` faults of one kind (`status`: the HTTP status it answers with)."""
        with self._lock:
            self._faults.extend([(kind, status)] * count)

    def _take_fault(self) -> tuple[str, int] | None:
        """The next queued fault (kind, status), or None."""
        with self._lock:
            return self._faults.pop(0) if self._faults else None
