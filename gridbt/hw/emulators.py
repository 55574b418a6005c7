"""Real-transport stand-ins for the robot: an EA09 board on a pseudo-terminal and an AXIS
camera on a loopback HTTP server.

Both speak the same bytes as the hardware (the EA09's 47/101-byte frames, VAPIX's HTTP
requests), so the real adapters (ea09.py,
vapix.py) run unchanged against them. Coupling to a simulator is by callbacks: the board
emulator reports commanded wheel speeds through `on_wheels(rpm0, rpm1, rpm2)` and reads
`sensors()` for bumper/distances/battery/encoder positions; the camera emulator serves
`frame_source()`. `SimBridge` supplies all three from gridbt's simulator, run in step
with the wall clock.
Faults can be injected for tests: dropped bytes, garbage, a silent board; latency, HTTP
errors, error bodies and corrupt images.
"""

from __future__ import annotations

import base64
import collections
import errno
import hashlib
import os
import secrets
import select
import socket
import struct
import threading
import time
import tty
from collections.abc import Callable, Mapping, Sequence
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

import cv2
import numpy as np

from gridbt.hw import ea09
from gridbt.hw.sim import Simulator
from gridbt.kinematics import DEFAULT_GEOMETRY

WheelsCallback = Callable[[float, float, float], None]
SensorsProvider = Callable[[], Mapping[str, Any]]
FrameSource = Callable[[], np.ndarray]


# ----- EA09 board ------------------------------------------------------------------------
class Ea09Emulator:
    """Plays the I/O board on a pty: answers each complete request at once, integrates the
    commanded wheel speeds into encoder positions and records every request it received.

    `port` is the slave device path to hand to EA09Base. Like the firmware, motors stop
    when set-points are not refreshed within `firmware_timeout_ms`.
    """

    def __init__(
        self,
        *,
        firmware: tuple[int, int, int] = (1, 2, 3),
        battery_v: float = 24.0,
        current_a: float = 0.8,
        bumper: bool = False,
        distances_m: Sequence[float] | None = None,
        on_wheels: WheelsCallback | None = None,
        sensors: SensorsProvider | None = None,
        firmware_timeout_ms: float = 200.0,
        history: int = 100000,
    ) -> None:
        self.firmware = firmware
        self.battery_v = battery_v
        self.current_a = current_a
        self.bumper = bumper
        self._distances_v = [ea09.distance_to_voltage(0.41)] * 9
        if distances_m is not None:
            self.set_distances_m(distances_m)
        self.on_wheels = on_wheels
        self.sensors = sensors
        self.firmware_timeout_s = firmware_timeout_ms / 1000.0
        self.silent = False
        self._lock = threading.Lock()
        self._requests: collections.deque[ea09.Request] = collections.deque(maxlen=history)
        self._request_times: collections.deque[float] = collections.deque(maxlen=history)
        self._raw: collections.deque[bytes] = collections.deque(maxlen=history)
        self._parser = ea09.FrameParser(ea09.REQUEST_LEN)
        self._rpm = (0.0, 0.0, 0.0)
        self._speed = (0, 0, 0)
        self._pos = np.zeros(3)
        self._t0 = time.monotonic()
        self._last_t = self._t0
        self._garbage = b""
        self._drop: list[int] = []
        self.replies_sent = 0
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- life cycle --
    def start(self) -> Ea09Emulator:
        """Start answering requests in a background thread."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="ea09-emulator", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        """Stop the thread and close the pty (idempotent)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self._master = self._slave = -1

    def __enter__(self) -> Ea09Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- what the test sees and sets --
    @property
    def requests(self) -> list[ea09.Request]:
        """Every decoded request received so far (oldest first, bounded history)."""
        with self._lock:
            return list(self._requests)

    @property
    def raw_requests(self) -> list[bytes]:
        """The 47-byte frames received, as bytes (same order as `requests`)."""
        with self._lock:
            return list(self._raw)

    @property
    def request_times(self) -> list[float]:
        """time.monotonic() of each recorded request."""
        with self._lock:
            return list(self._request_times)

    @property
    def last_request(self) -> ea09.Request | None:
        """The newest request, or None before the first."""
        with self._lock:
            return self._requests[-1] if self._requests else None

    @property
    def positions(self) -> tuple[int, int, int]:
        """Current encoder positions (ticks)."""
        with self._lock:
            return tuple(int(round(p)) for p in self._pos)  # type: ignore[return-value]

    @property
    def bad_frames(self) -> int:
        """Requests dropped for bad framing."""
        return self._parser.bad_frames

    def set_distances_m(self, metres: Sequence[float]) -> None:
        """Set the 9 IR sensors to show these distances (via the inverse of the sensors' curve)."""
        self.set_distances_v([ea09.distance_to_voltage(m) for m in metres])

    def set_distances_v(self, volts: Sequence[float]) -> None:
        """Set the 9 IR sensor voltages directly."""
        if len(volts) != 9:
            raise ValueError(f"expected 9 distance sensor values, got {len(volts)}")
        self._distances_v = [float(v) for v in volts]

    def inject_garbage(self, data: bytes) -> None:
        """Send these bytes before the next reply."""
        with self._lock:
            self._garbage += data

    def drop_bytes(self, n: int = 10, replies: int = 1) -> None:
        """Leave `n` bytes out of the middle of each of the next `replies` replies."""
        with self._lock:
            self._drop.extend([n] * replies)

    # -- the board --
    def _run(self) -> None:
        idle_zeroed = True
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._master], [], [], 0.02)
            except (OSError, ValueError):
                return
            if not ready:
                now = time.monotonic()
                if not idle_zeroed and now - self._last_t > self.firmware_timeout_s:
                    self._integrate(now)
                    idle_zeroed = True
                    if self.on_wheels:
                        self.on_wheels(0.0, 0.0, 0.0)
                continue
            try:
                data = os.read(self._master, 4096)
            except BlockingIOError:
                continue
            except OSError:
                return
            for frame in self._parser.feed(data):
                self._handle(ea09.decode_request(frame), frame)
                idle_zeroed = False

    def _integrate(self, now: float) -> None:
        """Advance encoders with the current command (motors stop after the firmware timeout)."""
        with self._lock:
            elapsed = now - self._last_t
            dt = min(elapsed, self.firmware_timeout_s)
            if dt > 0:
                ticks_per_s = np.array(self._rpm) * DEFAULT_GEOMETRY.ticks_per_rev / 60.0
                self._pos += ticks_per_s * dt
            self._last_t = now
            if elapsed >= self.firmware_timeout_s:
                self._rpm, self._speed = (0.0, 0.0, 0.0), (0, 0, 0)

    def _handle(self, req: ea09.Request, frame: bytes) -> None:
        now = time.monotonic()
        self._integrate(now)
        with self._lock:
            self._requests.append(req)
            self._raw.append(frame)
            self._request_times.append(now)
            self._rpm = req.rpm
            s0, s1, s2 = (int(round(r / ea09.RPM_PER_SPEED)) for r in req.rpm)
            self._speed = (s0, s1, s2)
            for i, reset in enumerate(req.reset_position):
                if reset:
                    self._pos[i] = 0.0
        if self.on_wheels:
            self.on_wheels(*req.rpm)
        if self.silent:
            return
        bumper, dist_v, battery = self.bumper, list(self._distances_v), self.battery_v
        if self.sensors:
            extra = self.sensors()
            bumper = bool(extra.get("bumper", bumper))
            if "distances_m" in extra:
                dist_v = [ea09.distance_to_voltage(m) for m in extra["distances_m"]]
            battery = float(extra.get("battery_v", battery))
            if "positions" in extra:
                with self._lock:
                    self._pos = np.array(extra["positions"], dtype=float)
        with self._lock:
            reply = ea09.Reply(
                firmware=self.firmware,
                battery_raw=int(round(battery * ea09.BATTERY_SCALE)),
                current_raw=int(round(self.current_a * ea09.CURRENT_SCALE)),
                speed=self._speed,
                position=tuple(int(round(p)) for p in self._pos),  # type: ignore[arg-type]
                motor_current_raw=tuple(int(abs(s) * 2) for s in self._speed),  # type: ignore[arg-type]
                bumper=bumper,
                timer_ms=int((now - self._t0) * 1000.0),
                distance_raw=tuple(int(round(v / ea09.VOLT_PER_RAW)) for v in dist_v),
            )
            out = ea09.encode_reply(reply)
            if self._drop:
                n = self._drop.pop(0)
                out = out[:40] + out[40 + n:]
            out, self._garbage = self._garbage + out, b""
        self._write(out)
        self.replies_sent += 1

    def _write(self, data: bytes) -> None:
        """Write to the pty; drop what does not fit (nobody reading) rather than block."""
        try:
            os.write(self._master, data)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EIO):
                raise


# ----- images ----------------------------------------------------------------------------
def encode_bmp(image: np.ndarray, top_down: bool = False) -> bytes:
    """BGR uint8 image → 24-bit BMP bytes, bottom-up (default) or top-down (negative height)."""
    h, w = image.shape[:2]
    stride = (w * 3 + 3) // 4 * 4
    rows = np.zeros((h, stride), np.uint8)
    rows[:, : w * 3] = np.ascontiguousarray(image[:, :, :3]).reshape(h, w * 3)
    if not top_down:
        rows = rows[::-1]
    pixels = rows.tobytes()
    header = struct.pack("<2sIHHI", b"BM", 54 + len(pixels), 0, 0, 54)
    info = struct.pack("<IiiHHIIiiII", 40, w, -h if top_down else h, 1, 24, 0, len(pixels),
                       2835, 2835, 0, 0)
    return header + info + pixels


def synthetic_floor(width: int = 160, height: int = 120, offset_px: int = 0) -> np.ndarray:
    """A grey speckled floor with a vertical red tape band (a stand-in camera picture)."""
    rng = np.random.default_rng(7)
    img = np.clip(rng.normal(150, 25, (height, width, 1)), 0, 255).astype(np.uint8).repeat(3, 2)
    band = max(2, width // 16)
    c = width // 2 + offset_px
    img[:, max(0, c - band // 2): max(0, c + band // 2)] = (40, 30, 200)
    return img


# ----- VAPIX camera ----------------------------------------------------------------------
class VapixEmulator:
    """An AXIS camera on 127.0.0.1: jpg, bmp, mjpg, imagesize and param endpoints.

    Auth: "digest" (default), "basic" or "none". Faults: `latency_s`, `fail_next(status)`,
    `error_body_next()` (200 with a `# Error` body), `corrupt_next()` (truncated images),
    `force_size` (serve and report a size regardless of the request).
    """

    def __init__(
        self,
        *,
        user: str = "root",
        password: str | None = None,
        auth: str = "digest",
        resolutions: Sequence[str] = ("640x480", "480x360", "320x240", "240x180", "160x120"),
        frame_source: FrameSource | None = None,
        frames: Sequence[np.ndarray | str | Path] | None = None,
        latency_s: float | Callable[[], float] = 0.0,
        bmp_top_down: bool = False,
        mjpeg_content_length: bool = True,
        boundary: str = "myboundary",
        imagesize: bool = True,
        force_size: tuple[int, int] | None = None,
        forbid: bool = False,
        realm: str = "AXIS_00408C000000",
    ) -> None:
        if auth not in ("digest", "basic", "none"):
            raise ValueError(f"auth must be digest, basic or none, got {auth!r}")
        self.user, self._password, self.auth, self.realm = user, password, auth, realm
        self.resolutions = tuple(resolutions)
        self.frame_source = frame_source
        self._frames = [self._load(f) for f in frames] if frames else None
        self.latency_s = latency_s
        self.bmp_top_down = bmp_top_down
        self.mjpeg_content_length = mjpeg_content_length
        self.boundary = boundary
        self.imagesize = imagesize
        self.force_size = force_size
        self.forbid = forbid
        self._lock = threading.Lock()
        self._faults: list[tuple[str, int]] = []
        self._nonces: set[str] = set()
        self._conns: set[socket.socket] = set()
        self.log: list[tuple[str, str, str]] = []  # (path with query, auth scheme used, status)
        self.frames_served = 0
        self.connections = 0
        self._stopping = threading.Event()
        self._server = ThreadingHTTPServer(("127.0.0.1", 0), self._handler_class())
        self._server.daemon_threads = True
        self._thread: threading.Thread | None = None

    @staticmethod
    def _load(item: np.ndarray | str | Path) -> np.ndarray:
        if isinstance(item, np.ndarray):
            return item
        img = cv2.imread(str(item), cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f"cannot read image file {item}")
        return img

    # -- life cycle --
    @property
    def url(self) -> str:
        """Base URL of the emulated camera (loopback)."""
        return f"http://127.0.0.1:{self._server.server_address[1]}"

    def start(self) -> VapixEmulator:
        """Serve in a background thread."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._server.serve_forever,
                                            kwargs={"poll_interval": 0.05},
                                            name="vapix-emulator", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        """Stop serving, end streams and close the socket (idempotent)."""
        self._stopping.set()
        if self._thread is not None:
            self._server.shutdown()
            self._thread.join(timeout=2.0)
            self._thread = None
        with self._lock:
            conns = list(self._conns)
        for conn in conns:
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        self._server.server_close()

    def __enter__(self) -> VapixEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- fault injection --
    def fail_next(self, status: int = 500, count: int = 1) -> None:
        """Answer the next `count` image requests with this HTTP status."""
        with self._lock:
            self._faults.extend([("status", status)] * count)

    def error_body_next(self, count: int = 1) -> None:
        """Answer the next `count` image requests with 200 and a `# Error` text body."""
        with self._lock:
            self._faults.extend([("error", 200)] * count)

    def wrong_type_next(self, count: int = 1) -> None:
        """Answer the next `count` image requests with 200 and an HTML page."""
        with self._lock:
            self._faults.extend([("html", 200)] * count)

    def corrupt_next(self, count: int = 1) -> None:
        """Truncate the next `count` image bodies."""
        with self._lock:
            self._faults.extend([("corrupt", 200)] * count)

    def _take_fault(self) -> tuple[str, int] | None:
        with self._lock:
            return self._faults.pop(0) if self._faults else None

    # -- content --
    def frame(self, width: int, height: int) -> np.ndarray:
        """The next picture at this size, from the callback, the file list or a synthetic floor."""
        with self._lock:
            n = self.frames_served
            self.frames_served += 1
        if self.frame_source is not None:
            img = self.frame_source()
        elif self._frames:
            img = self._frames[n % len(self._frames)]
        else:
            img = synthetic_floor(width, height)
        if img.shape[1] != width or img.shape[0] != height:
            img = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
        return img

    def _delay(self) -> None:
        lat = self.latency_s() if callable(self.latency_s) else self.latency_s
        if lat > 0:
            self._stopping.wait(lat)

    def _check_auth(self, header: str | None, method: str, uri: str) -> str | None:
        """The scheme that authenticated the request, or None."""
        if self.auth == "none":
            return "none"
        if not header:
            return None
        scheme, _, rest = header.partition(" ")
        if self.auth == "basic" and scheme.lower() == "basic":
            try:
                user, _, pw = base64.b64decode(rest.strip()).decode().partition(":")
            except (ValueError, UnicodeDecodeError):
                return None
            return "basic" if (user, pw) == (self.user, self._password) else None
        if self.auth == "digest" and scheme.lower() == "digest":
            p = _parse_auth_params(rest)
            if p.get("username") != self.user or p.get("nonce") not in self._nonces:
                return None
            if p.get("uri") != uri:
                return None
            ha1 = _md5(f"{self.user}:{self.realm}:{self._password}")
            ha2 = _md5(f"{method}:{uri}")
            if p.get("qop"):
                mid = f"{p['nonce']}:{p.get('nc')}:{p.get('cnonce')}:{p['qop']}"
                expect = _md5(f"{ha1}:{mid}:{ha2}")
            else:
                expect = _md5(f"{ha1}:{p['nonce']}:{ha2}")
            return "digest" if secrets.compare_digest(expect, p.get("response", "")) else None
        return None

    def _challenge(self) -> str:
        if self.auth == "basic":
            return f'Basic realm="{self.realm}"'
        nonce = secrets.token_hex(16)
        with self._lock:
            self._nonces.add(nonce)
        return f'Digest realm="{self.realm}", nonce="{nonce}", algorithm=MD5, qop="auth"'

    def _handler_class(self) -> type[BaseHTTPRequestHandler]:
        emu = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"
            timeout = 5.0
            disable_nagle_algorithm = True

            def setup(self) -> None:
                super().setup()
                with emu._lock:
                    emu._conns.add(self.connection)
                    emu.connections += 1

            def finish(self) -> None:
                with emu._lock:
                    emu._conns.discard(self.connection)
                try:
                    super().finish()
                except OSError:
                    pass

            def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
                """Silent: tests read `emu.log` instead."""

            def _send(self, status: int, ctype: str, body: bytes,
                      headers: Mapping[str, str] | None = None) -> None:
                self.send_response(status)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                for k, v in (headers or {}).items():
                    self.send_header(k, v)
                self.end_headers()
                self.wfile.write(body)

            def do_GET(self) -> None:  # noqa: N802
                try:
                    self._get()
                except (BrokenPipeError, ConnectionResetError):
                    self.close_connection = True

            def _get(self) -> None:
                parts = urlsplit(self.path)
                query = {k: v[-1] for k, v in parse_qs(parts.query).items()}
                scheme = emu._check_auth(self.headers.get("Authorization"), "GET", self.path)
                if scheme is None:
                    emu.log.append((self.path, "", "401"))
                    if emu.forbid and self.headers.get("Authorization"):
                        self._send(403, "text/plain", b"Forbidden\n")
                    else:
                        self._send(401, "text/html", b"<html>401 Unauthorized</html>\n",
                                   {"WWW-Authenticate": emu._challenge()})
                    return
                emu.log.append((self.path, scheme, "200"))
                route = {
                    "/axis-cgi/jpg/image.cgi": self._image,
                    "/axis-cgi/bitmap/image.bmp": self._image,
                    "/axis-cgi/mjpg/video.cgi": self._mjpeg,
                    "/axis-cgi/param.cgi": self._param,
                }.get(parts.path)
                if parts.path == "/axis-cgi/imagesize.cgi" and emu.imagesize:
                    route = self._imagesize
                if route is None:
                    self._send(404, "text/html", b"<html>404 Not Found</html>\n")
                    return
                route(parts.path, query)

            def _size(self, query: Mapping[str, str]) -> tuple[int, int] | None:
                if emu.force_size:
                    return emu.force_size
                res = query.get("resolution", emu.resolutions[0])
                if res not in emu.resolutions:
                    self._send(200, "text/plain", f"# Error: Invalid resolution {res}\r\n".encode())
                    return None
                w, h = res.split("x")
                return int(w), int(h)

            def _imagesize(self, path: str, query: Mapping[str, str]) -> None:
                size = self._size(query)
                if size:
                    body = f"image width = {size[0]}\r\nimage height = {size[1]}\r\n"
                    self._send(200, "text/plain", body.encode())

            def _param(self, path: str, query: Mapping[str, str]) -> None:
                group = query.get("group", "")
                if query.get("action") == "list" and group == "Properties.Image.Resolution":
                    body = f"root.Properties.Image.Resolution={','.join(emu.resolutions)}\n"
                else:
                    body = f"# Error: Error -1 getting param in group '{group}'\n"
                self._send(200, "text/plain", body.encode())

            def _image(self, path: str, query: Mapping[str, str]) -> None:
                fault = emu._take_fault()
                if fault and fault[0] in ("status", "error", "html"):
                    emu._delay()
                    status, ctype, body = {
                        "status": (fault[1], "text/html",
                                   f"<html>{fault[1]} Error</html>\n".encode()),
                        "error": (200, "text/plain", b"# Error: image not available\r\n"),
                        "html": (200, "text/html", b"<html><body>Welcome</body></html>\n"),
                    }[fault[0]]
                    self._send(status, ctype, body)
                    return
                size = self._size(query)
                if size is None:
                    return
                img = emu.frame(*size)  # captured now, delivered after the latency
                emu._delay()
                if path.endswith(".bmp"):
                    body, ctype = encode_bmp(img, emu.bmp_top_down), "image/bitmap"
                else:
                    body, ctype = _jpeg(img, query.get("compression")), "image/jpeg"
                if fault and fault[0] == "corrupt":
                    body = body[: len(body) // 2]
                self._send(200, ctype, body)

            def _mjpeg(self, path: str, query: Mapping[str, str]) -> None:
                size = self._size(query)
                if size is None:
                    return
                fps = max(1.0, float(query.get("fps", "10") or 10))
                self.send_response(200)
                self.send_header("Content-Type",
                                 f"multipart/x-mixed-replace;boundary={emu.boundary}")
                self.send_header("Connection", "close")
                self.end_headers()
                self.close_connection = True
                while not emu._stopping.is_set():
                    img = emu.frame(*size)
                    emu._delay()
                    fault = emu._take_fault()
                    data = _jpeg(img, query.get("compression"))
                    if fault and fault[0] == "corrupt":
                        data = data[: len(data) // 2]
                    head = f"--{emu.boundary}\r\nContent-Type: image/jpeg\r\n"
                    if emu.mjpeg_content_length:
                        head += f"Content-Length: {len(data)}\r\n"
                    self.wfile.write(head.encode() + b"\r\n" + data + b"\r\n")
                    self.wfile.flush()
                    emu._stopping.wait(1.0 / fps)

        return Handler


def _jpeg(img: np.ndarray, compression: str | None) -> bytes:
    quality = 100 - int(compression) if compression and compression.isdigit() else 90
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, max(1, min(100, quality))])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return buf.tobytes()


def _md5(text: str) -> str:
    return hashlib.md5(text.encode()).hexdigest()


def _parse_auth_params(text: str) -> dict[str, str]:
    """`a="x", b=y` → {"a": "x", "b": "y"} (the Digest Authorization header)."""
    out: dict[str, str] = {}
    i, n = 0, len(text)
    while i < n:
        while i < n and text[i] in " ,":
            i += 1
        eq = text.find("=", i)
        if eq < 0:
            break
        key = text[i:eq].strip().lower()
        i = eq + 1
        if i < n and text[i] == '"':
            end = text.find('"', i + 1)
            end = n if end < 0 else end
            out[key] = text[i + 1:end]
            i = end + 1
        else:
            end = text.find(",", i)
            end = n if end < 0 else end
            out[key] = text[i:end].strip()
            i = end
    return out


# ----- coupling to the simulator -----------------------------------------------------------
class SimBridge:
    """gridbt's simulator run in step with the wall clock, feeding both emulators:
    `on_wheels` drives the simulated body, `sensors` reads its bumper, IR sensors, battery
    and wheel encoders, `frame` renders what its camera sees now, `latency_s` draws a
    capture latency from the simulator's `sim.camera` figures."""

    def __init__(self, sim: Simulator) -> None:
        self.sim = sim
        self._lock = threading.Lock()
        self._wall0 = time.monotonic()
        self._rng = np.random.default_rng(self.sim.config.seed)
        self._frames = 0
        self.commands = 0

    def sync(self) -> float:
        """Advance the simulation to the wall-clock time since start; returns it."""
        with self._lock:
            t = time.monotonic() - self._wall0
            self.sim.clock.advance_to(t)
            return t

    def on_wheels(self, rpm0: float, rpm1: float, rpm2: float) -> None:
        """The board was asked for these motor speeds: command the simulated body."""
        from gridbt.kinematics import robot_velocity

        vx, vy, w = robot_velocity(rpm0, rpm1, rpm2)
        self.sync()
        with self._lock:
            self.sim.command(vx, vy, w)
            self.commands += 1

    def sensors(self) -> dict[str, Any]:
        """Bumper, IR distances, battery and encoder ticks of the simulated robot now."""
        self.sync()
        with self._lock:
            f = self.sim.read()
        return {"bumper": f.bumper, "distances_m": f.distances_m, "battery_v": f.battery_v,
                "positions": f.extra["ticks"]}

    def frame(self) -> np.ndarray:
        """The simulated camera's view from the robot's true pose now (with the sim's faults)."""
        self.sync()
        with self._lock:
            t, pose = self.sim.clock.now(), self.sim.true_pose()
            self._frames += 1
            k = self._frames
        return self.sim.camera.render_at(t, pose, k)

    def latency_s(self) -> float:
        """A capture latency like the simulated camera's (typical ± jitter, rare spikes)."""
        c = self.sim.config.camera
        with self._lock:
            spike = self._rng.random() < c.spike_prob
            jitter = self._rng.uniform(-c.jitter_ms, c.jitter_ms)
        return max(0.0, (c.spike_ms if spike else c.latency_ms) + jitter) / 1000.0


class EmulatedRobot:
    """Both emulators coupled to a simulator: what `gridbt hw emulate` runs.

    The camera asks for Digest credentials when a password is given, none otherwise.
    """

    def __init__(self, sim: Simulator, *, user: str = "root", password: str | None = None,
                 auth: str = "digest", latency_s: float | None = None) -> None:
        self.bridge = SimBridge(sim)
        w, h = self.bridge.sim.camera_model.resolution
        sizes = ("640x480", "480x360", "320x240", "240x180", "160x120")
        self.board = Ea09Emulator(on_wheels=self.bridge.on_wheels, sensors=self.bridge.sensors)
        try:
            self.camera = VapixEmulator(
                user=user, password=password, auth=auth if password is not None else "none",
                resolutions=tuple(dict.fromkeys((f"{w}x{h}", *sizes))),
                frame_source=self.bridge.frame,
                latency_s=self.bridge.latency_s if latency_s is None else latency_s,
            )
        except BaseException:
            self.board.close()
            raise

    @property
    def port(self) -> str:
        """The pty to give `hardware.base.port`."""
        return self.board.port

    @property
    def url(self) -> str:
        """The URL to give `hardware.camera.url`."""
        return self.camera.url

    def overrides(self) -> list[str]:
        """`--set` values that point a mission at these emulators."""
        return ["robot=robotino", f"hardware.base.port={self.port}",
                f"hardware.camera.url={self.url}"]

    def start(self) -> EmulatedRobot:
        """Start both emulators."""
        self.board.start()
        self.camera.start()
        return self

    def close(self) -> None:
        """Stop both emulators."""
        try:
            self.camera.close()
        finally:
            self.board.close()

    def __enter__(self) -> EmulatedRobot:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
