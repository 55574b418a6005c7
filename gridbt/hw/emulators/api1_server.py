"""The old Robotino's OpenRobotinoAPI 1 server on 127.0.0.1, with the board model behind it.

Written from the protocol's description: every message is `[id u8][length u16 LE]
[payload]`; the client sends IOControl (id 0, 76 bytes, the 47-byte request frame at +9);
the robot sends Info (id 6, 2000 bytes of NUL-padded text and a passive-mode byte) once,
then answers every IOControl with one IOStatus (id 1, 141 bytes: u16 link rate, the
101-byte reply frame at +2, the passive-mode byte at +121). Motors stop ~0.2 s after the
last IOControl; ~2 s after it the robot closes the connection. The first client is in
control; others are served in passive mode (their IOControl ignored, their IOStatus a
copy). After a bump (the bumper closing) the robot-side server ignores motion for
`bump_hold_s` (1 s, as REC's daemon): the frames it passes to the board ask for zero
until then. The IOStatus carries the robot's own odometry at +122/+126/+130 (f32 x mm, y mm,
phi degrees, as OpenRobotinoAPI 1's Odometry class reports them), integrated from the
motor speeds with the Robotino 2 drive layout (wheel radius 40 mm, centre to wheel 132
mm, gear 16: REC's controld2) and set by an IOControl whose +56 flag is set (+57/+61/+65
the new x, y, phi). Faults: `silent`, `latency_s`, `busy` (ConnectionBusy, id 5, for new clients),
`garbage_frames` (random bytes where the reply frame should be), `inject_garbage(bytes)`
(bytes in the stream), `drop_connections()`, and `close()` (the robot gone).
"""

from __future__ import annotations

import math
import random
import select
import socket
import struct
import threading
import time

import numpy as np

from gridbt.hw.emulators.ioboard import BoardModel

_HEAD = struct.Struct("<BH")

#: Robotino 2 drive layout (controld2): wheel radius m, centre to wheel m, gear
RW, RB, GEAR = 0.040, 0.132, 16.0
_DIRS = np.array([[-math.sqrt(3) / 2, 0.5, RB], [0.0, -1.0, RB], [math.sqrt(3) / 2, 0.5, RB]])
_RPM_PER = 60.0 * GEAR / (2 * math.pi * RW)   # motor rpm per m/s at the wheel


def body_velocity(rpm: tuple[float, float, float]) -> tuple[float, float, float]:
    """Motor rpm → (vx m/s, vy m/s, omega rad/s): the inverse of m_i = (d_i·v + rb·ω)·k
    with wheels at 60°, 180°, 300°."""
    vx, vy, w = np.linalg.solve(_DIRS, np.array(rpm, dtype=float) / _RPM_PER)
    return float(vx), float(vy), float(w)


def _message(msg_id: int, payload: bytes) -> bytes:
    return _HEAD.pack(msg_id, len(payload)) + payload


class Api1Emulator:
    """An OpenRobotinoAPI 1 robot on 127.0.0.1 (`port` is the listening port)."""

    def __init__(self, model: BoardModel | None = None, *, info_text: str = "firmware: 670",
                 link_rate_hz: int = 55, close_after_s: float = 2.0) -> None:
        self.model = model or BoardModel()
        self.info_text = info_text
        self.link_rate_hz = link_rate_hz
        self.close_after_s = close_after_s
        self.silent = False
        self.latency_s = 0.0
        self.busy = False
        #: the reply frame inside every IOStatus replaced by random bytes
        self.garbage_frames = False
        self._rng = random.Random(9)
        self._garbage = b""
        self._lock = threading.Lock()
        self._server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._server.bind(("127.0.0.1", 0))
        self._server.listen(8)
        self.port = self._server.getsockname()[1]
        self.host = "127.0.0.1"
        self._stop = threading.Event()
        self._clients: dict[int, socket.socket] = {}
        self._active: int | None = None
        self._threads: list[threading.Thread] = []
        self._accept_thread: threading.Thread | None = None
        self.connections = 0
        self.passive_clients = 0
        self.iostatus_sent = 0
        self.closed_idle = 0
        #: motion ignored this long after the bumper closes (REC's daemon: 1 s)
        self.bump_hold_s = 1.0
        self.bump_holds = 0
        self._bumped = False
        self._hold_until = -1e9
        self._odo = [0.0, 0.0, 0.0]     # x m, y m, phi rad (the robot's own odometry)
        self._odo_t: float | None = None

    # -- life cycle --
    def start(self) -> Api1Emulator:
        """Accept clients in a background thread."""
        if self._accept_thread is None:
            self._accept_thread = threading.Thread(target=self._accept, name="api1-emulator",
                                                   daemon=True)
            self._accept_thread.start()
        return self

    def close(self) -> None:
        """Stop serving: every connection and the listening socket close (idempotent)."""
        self._stop.set()
        self.drop_connections()
        try:
            self._server.close()
        except OSError:
            pass
        for t in [self._accept_thread, *self._threads]:
            if t is not None and t is not threading.current_thread():
                t.join(timeout=2.0)

    def __enter__(self) -> Api1Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- faults --
    def inject_garbage(self, data: bytes) -> None:
        """Send these bytes to the controlling client before its next IOStatus."""
        with self._lock:
            self._garbage += data

    def drop_connections(self) -> None:
        """Reset every client connection now (the Wi-Fi dropped)."""
        with self._lock:
            socks = list(self._clients.values())
        for s in socks:
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    @property
    def odometry(self) -> tuple[float, float, float]:
        """The robot's own odometry as IOStatus carries it: x mm, y mm, phi degrees."""
        with self._lock:
            x, y, phi = self._odo
        return x * 1000.0, y * 1000.0, math.degrees(phi)

    def _update_odometry(self, control: bytes | None) -> None:
        """Integrate the motor speeds since the last call; an IOControl with +56 set puts
        the odometry at its +57/+61/+65 (mm, mm, degrees)."""
        now = time.monotonic()
        vx, vy, w = body_velocity(self.model.rpm)
        with self._lock:
            if self._odo_t is not None:
                dt = min(now - self._odo_t, 1.0)
                x, y, phi = self._odo
                phi += w * dt
                x += (math.cos(phi) * vx - math.sin(phi) * vy) * dt
                y += (math.sin(phi) * vx + math.cos(phi) * vy) * dt
                self._odo = [x, y, math.remainder(phi, 2 * math.pi)]
            self._odo_t = now
            if control is not None and control[56]:
                x_mm, y_mm, phi_deg = struct.unpack_from("<3f", control, 57)
                self._odo = [x_mm / 1000.0, y_mm / 1000.0, math.radians(phi_deg)]

    def _held(self, frame: bytes) -> bytes:
        """The request as the robot-side server passes it on: zero speed on motors 0-2
        (brake-off bit and |speed| cleared) while the bump hold lasts."""
        pressed = self.model.bumper_now()
        now = time.monotonic()
        with self._lock:
            if pressed and not self._bumped:
                self._hold_until = now + self.bump_hold_s
                self.bump_holds += 1
            self._bumped = pressed
            holding = now < self._hold_until
        if not holding:
            return frame
        out = bytearray(frame)
        for motor in range(3):
            out[4 + 10 * motor] &= 0xFE
            out[4 + 10 * motor + 2] = 0
        return bytes(out)

    # -- serving --
    def _accept(self) -> None:
        n = 0
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._server], [], [], 0.02)
            except (OSError, ValueError):
                return
            self.model.idle()
            if not ready:
                continue
            try:
                conn, _ = self._server.accept()
            except OSError:
                return
            n += 1
            self.connections += 1
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            if self.busy:
                try:
                    conn.sendall(_message(5, b""))
                finally:
                    conn.close()
                continue
            with self._lock:
                self._clients[n] = conn
                if self._active is None:
                    self._active = n
                else:
                    self.passive_clients += 1
            t = threading.Thread(target=self._serve, args=(n, conn), name=f"api1-client-{n}",
                                 daemon=True)
            self._threads.append(t)
            t.start()

    def _serve(self, n: int, conn: socket.socket) -> None:
        buf = bytearray()
        info_sent = False
        last_control = time.monotonic()
        try:
            while not self._stop.is_set():
                ready, _, _ = select.select([conn], [], [], 0.02)
                if time.monotonic() - last_control > self.close_after_s:
                    self.closed_idle += 1
                    return
                if not ready:
                    continue
                data = conn.recv(65536)
                if not data:
                    return
                buf += data
                while len(buf) >= 3:
                    msg_id, length = _HEAD.unpack_from(buf, 0)
                    if length > 32000:
                        return  # not a client this robot understands
                    if len(buf) < 3 + length:
                        break
                    payload = bytes(buf[3:3 + length])
                    del buf[:3 + length]
                    if msg_id != 0 or length != 76:
                        continue
                    last_control = time.monotonic()
                    with self._lock:
                        passive = self._active != n
                    if passive:
                        reply = self.model.reply()
                        self._update_odometry(None)
                    else:
                        self._update_odometry(payload)   # the speeds until now, then set
                        reply = self.model.handle(self._held(payload[9:56]))
                    if self.silent:
                        continue
                    if self.garbage_frames:
                        reply = bytes(self._rng.randrange(256) for _ in range(101))
                    if not info_sent:
                        text = self.info_text.encode("latin-1")[:2000].ljust(2000, b"\0")
                        conn.sendall(_message(6, text + bytes([1 if passive else 0])))
                        info_sent = True
                    if self.latency_s:
                        self._stop.wait(self.latency_s)
                    status = (struct.pack("<H", self.link_rate_hz) + reply + bytes(18)
                              + bytes([1 if passive else 0])
                              + struct.pack("<3f", *self.odometry) + bytes(7))
                    with self._lock:
                        garbage, self._garbage = (self._garbage, b"") if not passive \
                            else (b"", self._garbage)
                    conn.sendall(garbage + _message(1, status))
                    self.iostatus_sent += 1
        except OSError:
            return
        finally:
            with self._lock:
                self._clients.pop(n, None)
                if self._active == n:
                    self._active = None
            try:
                conn.close()
            except OSError:
                pass
