"""The REST link's parts: one HTTP request with its deadline, and `Reader`, one sensor
endpoint polled by a thread and a connection of its own.

Why apart: the robot stops 200 ms after the last `/data/omnidrive`, so the drive post
must never queue behind a slow sensor read. `rest.RestBase` posts the drive from its link
thread on a session of its own; each sensor endpoint is a `Reader`, so a slow endpoint
(300 ms and more) only makes its own reading older.
"""

from __future__ import annotations

import json
import math
import threading
from collections.abc import Callable
from typing import Any

import requests

from gridbt.errors import BaseError
from gridbt.hw.drivers.vapix import short_reason
from gridbt.hw.interfaces import Clock


class Transient(Exception):
    """A failed request worth trying again next cycle (timeout, 5xx, refused, bad JSON)."""


def snippet(body: bytes | str, n: int = 60) -> str:
    """The start of a body, quoted, for a message."""
    text = body.decode("latin-1") if isinstance(body, bytes) else body
    text = text.strip().replace("\n", " ")
    return repr(text[:n] + ("…" if len(text) > n else ""))


def finite_numbers(value: Any, n: int, path: str) -> list[float]:
    """The first n entries of a JSON list, each a finite number, or Transient naming path."""
    if (not isinstance(value, list) or len(value) < n
            or not all(isinstance(v, int | float) and not isinstance(v, bool)
                       and math.isfinite(v) for v in value[:n])):
        raise Transient(f"GET {path} answered {snippet(json.dumps(value))}, expected "
                        f"{n} numbers")
    return [float(v) for v in value[:n]]


def request(session: requests.Session, method: str, url: str, path: str, sid: str,
            timeout: float, body: Any = None) -> requests.Response:
    """One request to the robot at `url`; Transient for what may pass (timeout, refused,
    5xx), BaseError for an answer that will not get better (3xx, 4xx)."""
    try:
        resp = session.request(method, f"{url}{path}", params={"sid": sid}, json=body,
                               timeout=timeout)
    except requests.Timeout:
        raise Transient(f"{method} {path}: no answer within {timeout * 1000:.0f} ms") from None
    except requests.RequestException as exc:
        raise Transient(f"{method} {path}: {short_reason(exc)}") from None
    if resp.status_code >= 500:
        raise Transient(f"{method} {path} answered HTTP {resp.status_code}")
    if resp.status_code >= 300:
        raise BaseError(f"robot at {url}: {method} {path} answered HTTP "
                        f"{resp.status_code} (is this a Robotino 4 with the REST API?)")
    return resp


class Reader:
    """One endpoint read every `period_s` by its own thread on its own session.

    `fetch(session)` does one read and returns the parsed value (raising Transient for a
    failure worth retrying, BaseError for one that is not). `newest()` is (value, time it
    came, count) or None; `problem` the last failure. A BaseError, or an unexpected
    exception, goes to `on_fatal` and ends the thread.
    """

    def __init__(self, path: str, period_s: float, fetch: Callable[[requests.Session], Any],
                 clock: Clock, on_fatal: Callable[[BaseError], None], link: str,
                 user_agent: str = "gridbt-rest") -> None:
        self.path = path
        self.period_s = period_s
        self._fetch = fetch
        self._clock = clock
        self._on_fatal = on_fatal
        self._link = link
        self.session = requests.Session()
        self.session.headers["User-Agent"] = user_agent
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._newest: tuple[Any, float, int] | None = None
        self.problem = "no answer yet"
        self.failures = 0
        self._thread = threading.Thread(target=self._run, daemon=True,
                                        name=f"rest {path.rsplit('/', 1)[-1]}")

    def start(self) -> None:
        """Begin reading."""
        self._thread.start()

    def newest(self) -> tuple[Any, float, int] | None:
        """(value, clock time it came, how many have come) of the newest reading."""
        with self._lock:
            return self._newest

    def _run(self) -> None:
        next_t = self._clock.now()
        count = 0
        while not self._stop.is_set():
            try:
                value = self._fetch(self.session)
            except Transient as exc:
                with self._lock:
                    self.problem, self.failures = str(exc), self.failures + 1
            except BaseError as exc:
                self._on_fatal(exc)
                return
            except Exception as exc:  # noqa: BLE001 - a dying reader must not go unnoticed
                self._on_fatal(BaseError(f"{self._link}: reading {self.path} failed: "
                                         f"{type(exc).__name__}: {exc}"))
                return
            else:
                count += 1
                with self._lock:
                    self._newest = (value, self._clock.now(), count)
                    self.problem = f"GET {self.path}: waiting for its next answer"
            next_t = max(next_t + self.period_s, self._clock.now())
            self._stop.wait(max(0.0, next_t - self._clock.now()))

    def stop(self) -> None:
        """Tell the thread to end (it ends after the request in flight)."""
        self._stop.set()

    def join(self, timeout: float) -> None:
        """Wait for the thread, then close the session."""
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        self.session.close()
