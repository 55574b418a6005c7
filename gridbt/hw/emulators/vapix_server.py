"""An AXIS camera on 127.0.0.1 speaking VAPIX over HTTP, and the image helpers emulators share.

Endpoints: jpg and bmp snapshots, the mjpg stream, imagesize and param; Basic or Digest
auth from a 401 challenge. Faults: latency, HTTP errors, `# Error` bodies, wrong content
types and corrupt images.
"""

from __future__ import annotations

import base64
import collections
import hashlib
import re
import secrets
import struct
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

import cv2
import numpy as np

from gridbt.hw.emulators.httpbase import EmulatorHandler, HttpEmulator

FrameSource = Callable[[], np.ndarray]
#: "basic+digest" offers both in two headers, "basic,digest" in one, Basic first either way
AUTH_MODES = ("digest", "basic", "none", "basic+digest", "basic,digest")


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
class VapixEmulator(HttpEmulator):
    """An AXIS camera on 127.0.0.1: jpg, bmp, mjpg, imagesize and param endpoints.

    Auth: "digest" (default), "basic" or "none". Faults: `latency_s`, `fail_next(status)`,
    `error_body_next()` (200 with a `# Error` body), `corrupt_next()` (truncated images),
    `force_size` (serve and report a size regardless of the request).

    `vapix_version` 3 (default) lists `root.Properties.API.HTTP.Version=3` and paces the
    mjpg stream by its `fps` argument; 2 (older firmware such as the AXIS 207W's 4.x)
    paces it by `req_fps` and ignores `fps`; `version_param=False` leaves the version group
    out (a `# Error` body, as cameras answer a group they lack).
    """

    _thread_name = "vapix-emulator"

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
        vapix_version: int = 3,
        version_param: bool = True,
    ) -> None:
        if auth not in AUTH_MODES:
            raise ValueError(f"auth must be one of {', '.join(AUTH_MODES)}, got {auth!r}")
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
        self.vapix_version = vapix_version
        self.version_param = version_param
        #: the frame rate each mjpg stream was asked for (None: no rate argument it knows)
        self.stream_rates: list[float | None] = []
        #: seconds between the bytes of an image body (0: sent at once); a trickling camera
        self.trickle_s = 0.0
        self._nonces: set[str] = set()
        self.log: list[tuple[str, str, str]] = []  # (path with query, auth scheme used, status)
        self.schemes_sent: list[str] = []  # the scheme of every Authorization header received
        self.frames_served = 0
        super().__init__()  # the socket opens last: nothing above may leave it open

    @staticmethod
    def _load(item: np.ndarray | str | Path) -> np.ndarray:
        if isinstance(item, np.ndarray):
            return item
        img = cv2.imread(str(item), cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f"cannot read image file {item}")
        return img

    # -- fault injection --
    def fail_next(self, status: int = 500, count: int = 1) -> None:
        """Answer the next `count` image (or stream) requests with this HTTP status; an
        open mjpg stream is dropped first, as a camera that restarts does."""
        self._add_faults("status", status, count)

    def error_body_next(self, count: int = 1) -> None:
        """Answer the next `count` image requests with 200 and a `# Error` text body."""
        self._add_faults("error", 200, count)

    def wrong_type_next(self, count: int = 1) -> None:
        """Answer the next `count` image requests with 200 and an HTML page."""
        self._add_faults("html", 200, count)

    def corrupt_next(self, count: int = 1, how: str = "truncate") -> None:
        """Corrupt the next `count` images: "truncate" cuts them in half; "splice" keeps the
        start and end markers and drops the middle (a frame that does not decode whole)."""
        if how not in ("truncate", "splice"):
            raise ValueError("how must be truncate or splice")
        self._add_faults(f"corrupt-{how}", 200, count)

    def _write_body(self, wfile: Any, body: bytes) -> None:
        """Write an image body, one byte per `trickle_s` when trickling."""
        if self.trickle_s <= 0:
            wfile.write(body)
            return
        for i in range(len(body)):
            if self._stopping.wait(self.trickle_s):
                return
            wfile.write(body[i:i + 1])
            wfile.flush()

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

    def _latency(self) -> float:
        """One capture latency, s (a fixed figure or the callback's)."""
        return self.latency_s() if callable(self.latency_s) else self.latency_s

    def _delay(self) -> None:
        lat = self._latency()
        if lat > 0:
            self._stopping.wait(lat)

    def _check_auth(self, header: str | None, method: str, uri: str) -> str | None:
        """The scheme that authenticated the request, or None."""
        if self.auth == "none":
            return "none"
        if not header:
            return None
        scheme, _, rest = header.partition(" ")
        if "basic" in self.auth and scheme.lower() == "basic":
            try:
                user, _, pw = base64.b64decode(rest.strip()).decode().partition(":")
            except (ValueError, UnicodeDecodeError):
                return None
            return "basic" if (user, pw) == (self.user, self._password) else None
        if "digest" in self.auth and scheme.lower() == "digest":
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

    def _challenges(self) -> list[tuple[str, str]]:
        """The WWW-Authenticate header(s) of a 401, Basic first when both are offered."""
        basic = f'Basic realm="{self.realm}"'
        nonce = secrets.token_hex(16)
        with self._lock:
            self._nonces.add(nonce)
        digest = f'Digest realm="{self.realm}", nonce="{nonce}", algorithm=MD5, qop="auth"'
        if self.auth == "basic":
            return [("WWW-Authenticate", basic)]
        if self.auth == "digest":
            return [("WWW-Authenticate", digest)]
        if self.auth == "basic+digest":
            return [("WWW-Authenticate", basic), ("WWW-Authenticate", digest)]
        return [("WWW-Authenticate", f"{basic}, {digest}")]

    def _handler_class(self) -> type[EmulatorHandler]:
        emu = self

        class Handler(EmulatorHandler):
            emulator = emu

            def _send(self, status: int, ctype: str, body: bytes,
                      headers: Sequence[tuple[str, str]] = ()) -> None:
                self.send_response(status)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                for k, v in headers:
                    self.send_header(k, v)
                self.end_headers()
                if ctype.startswith("image/"):
                    emu._write_body(self.wfile, body)
                else:
                    self.wfile.write(body)

            def _get(self) -> None:
                parts = urlsplit(self.path)
                query = {k: v[-1] for k, v in parse_qs(parts.query).items()}
                sent = self.headers.get("Authorization")
                if sent:
                    emu.schemes_sent.append(sent.split(" ", 1)[0].lower())
                scheme = emu._check_auth(sent, "GET", self.path)
                if scheme is None:
                    emu.log.append((self.path, "", "401"))
                    if emu.forbid and self.headers.get("Authorization"):
                        self._send(403, "text/plain", b"Forbidden\n")
                    else:
                        self._send(401, "text/html", b"<html>401 Unauthorized</html>\n",
                                   emu._challenges())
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
                elif (query.get("action") == "list" and group == "Properties.API.HTTP.Version"
                      and emu.version_param):
                    body = f"root.Properties.API.HTTP.Version={emu.vapix_version}\n"
                else:
                    body = f"# Error: Error -1 getting param in group '{group}'\n"
                self._send(200, "text/plain", body.encode())

            def _answer_fault(self, fault: tuple[str, int]) -> None:
                emu._delay()
                status, ctype, body = {
                    "status": (fault[1], "text/html",
                               f"<html>{fault[1]} Error</html>\n".encode()),
                    "error": (200, "text/plain", b"# Error: image not available\r\n"),
                    "html": (200, "text/html", b"<html><body>Welcome</body></html>\n"),
                }[fault[0]]
                self._send(status, ctype, body)

            def _image(self, path: str, query: Mapping[str, str]) -> None:
                fault = emu._take_fault()
                if fault and fault[0] in ("status", "error", "html"):
                    self._answer_fault(fault)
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
                body = _corrupt(body, fault)
                self._send(200, ctype, body)

            def _mjpeg(self, path: str, query: Mapping[str, str]) -> None:
                with emu._lock:   # a queued HTTP fault answers the stream request itself
                    queued = emu._faults[0] if emu._faults else None
                if queued is not None and queued[0] in ("status", "error", "html"):
                    fault = emu._take_fault()
                    if fault is not None:
                        self._answer_fault(fault)
                        return
                size = self._size(query)
                if size is None:
                    return
                arg = "req_fps" if emu.vapix_version == 2 else "fps"
                try:
                    asked: float | None = float(query[arg]) if arg in query else None
                except ValueError:
                    asked = None
                emu.stream_rates.append(asked)
                fps = max(1.0, min(30.0, asked or 10.0))   # the camera's default pace
                self.send_response(200)
                self.send_header("Content-Type",
                                 f"multipart/x-mixed-replace;boundary={emu.boundary}")
                self.send_header("Connection", "close")
                self.end_headers()
                self.close_connection = True
                # a streaming camera exposes on its own period and delivers each frame a
                # latency later, pipelined: the rate is the period whatever the latency
                period = 1.0 / fps
                next_capture = time.monotonic()
                pending: collections.deque[tuple[float, np.ndarray]] = collections.deque()
                while not emu._stopping.is_set():
                    with emu._lock:   # an HTTP fault queued: the camera drops the stream, and
                        queued = emu._faults[0] if emu._faults else None   # answers it next
                    if queued is not None and queued[0] in ("status", "error", "html"):
                        return
                    now = time.monotonic()
                    if now >= next_capture:
                        pending.append((now + emu._latency(), emu.frame(*size)))
                        next_capture = max(next_capture + period, now)
                    if pending and now >= pending[0][0]:
                        _, img = pending.popleft()
                        fault = emu._take_fault()
                        data = _corrupt(_jpeg(img, query.get("compression")), fault)
                        head = f"--{emu.boundary}\r\nContent-Type: image/jpeg\r\n"
                        if emu.mjpeg_content_length:
                            head += f"Content-Length: {len(data)}\r\n"
                        self.wfile.write(head.encode() + b"\r\n")
                        emu._write_body(self.wfile, data)
                        self.wfile.write(b"\r\n")
                        self.wfile.flush()
                        continue
                    due = min(next_capture, pending[0][0]) if pending else next_capture
                    emu._stopping.wait(max(0.0, due - time.monotonic()))

        return Handler


def _corrupt(body: bytes, fault: tuple[str, int] | None) -> bytes:
    """Apply a corrupt-truncate / corrupt-splice fault to an image body."""
    if not fault or not fault[0].startswith("corrupt"):
        return body
    if fault[0] == "corrupt-splice":
        return body[: len(body) // 3] + body[2 * len(body) // 3:]
    return body[: len(body) // 2]


def _jpeg(img: np.ndarray, compression: str | None) -> bytes:
    quality = 90
    if compression is not None and re.fullmatch(r"[0-9]{1,3}", compression):
        quality = 100 - int(compression)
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
