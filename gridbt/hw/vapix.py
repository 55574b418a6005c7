"""The AXIS camera over VAPIX HTTP (`/axis-cgi/...`): snapshots (BMP, JPEG) or an MJPEG stream.

Auth is negotiated from the first 401 (Basic or Digest); the password is handed in by the
caller (read from the environment variable the mission names) and never printed, logged
or put in an error message. A kept-alive Session, connect/read timeouts and bounded
retries with doubling backoff serve timeouts, 5xx answers and corrupt images; 401/403,
404, wrong content types and `# Error` bodies fail at once. Frames carry the request time.

A VAPIX snapshot blocks for ~230 ms at 160x120, so `LatestFrameCamera` grabs in a
background thread and hands out the newest frame without blocking.
"""

from __future__ import annotations

import re
import struct
import threading
import time
from collections.abc import Mapping
from urllib.parse import urlsplit

import cv2
import numpy as np
import requests
import urllib3
from requests.auth import AuthBase, HTTPBasicAuth, HTTPDigestAuth

from gridbt.errors import CameraError
from gridbt.hw.interfaces import Clock, Frame, WallClock

JPEG_PATH = "/axis-cgi/jpg/image.cgi"
BMP_PATH = "/axis-cgi/bitmap/image.bmp"
MJPEG_PATH = "/axis-cgi/mjpg/video.cgi"
IMAGESIZE_PATH = "/axis-cgi/imagesize.cgi"
PARAM_PATH = "/axis-cgi/param.cgi"
MODES = ("bmp", "jpeg", "mjpeg")

_WIDTH = re.compile(rb"width\s*=\s*(\d+)", re.IGNORECASE)
_HEIGHT = re.compile(rb"height\s*=\s*(\d+)", re.IGNORECASE)


class Secret:
    """Holds a password; its repr and str are '***' so dumps, traces and logs cannot leak it."""

    __slots__ = ("_value",)

    def __init__(self, value: str) -> None:
        self._value = value

    def reveal(self) -> str:
        """The password itself, for the auth handler only."""
        return self._value

    def __repr__(self) -> str:
        return "***"

    __str__ = __repr__


class _Retry(Exception):
    """A failure worth another attempt (timeout, connection, 5xx, corrupt image)."""


def _short(exc: BaseException) -> str:
    """The gist of a requests/urllib3 error, without the long connection-pool text."""
    text = str(exc)
    for needle, gist in (("refused", "connection refused"), ("timed out", "timed out"),
                         ("Name or service not known", "unknown host"),
                         ("reset by peer", "connection reset")):
        if needle in text:
            return gist
    m = re.search(r"\(Caused by (\w+)\(", text)
    return m.group(1) if m else type(exc).__name__


def decode_image(body: bytes, kind: str) -> np.ndarray | None:
    """JPEG or BMP bytes → BGR image, or None when the data is truncated or corrupt."""
    if kind == "jpeg":
        data = body.rstrip(b"\r\n")
        if not (data.startswith(b"\xff\xd8") and data.endswith(b"\xff\xd9")):
            return None
    else:
        if len(body) < 54 or body[:2] != b"BM":
            return None
        declared = struct.unpack_from("<I", body, 2)[0]
        offset = struct.unpack_from("<I", body, 10)[0]
        width, height, _, bits = struct.unpack_from("<iiHH", body, 18)
        stride = (abs(width) * bits // 8 + 3) // 4 * 4
        if declared > len(body) or offset + stride * abs(height) > len(body):
            return None
    img = cv2.imdecode(np.frombuffer(body, np.uint8), cv2.IMREAD_COLOR)
    return img if img is not None and img.size else None


class VapixCamera:
    """A `Camera` on an AXIS camera; `grab()` blocks for one capture (or one MJPEG part)."""

    def __init__(
        self,
        url: str,
        *,
        user: str | None = None,
        password: str | None = None,
        password_env: str | None = None,
        resolution: str = "160x120",
        mode: str = "bmp",
        compression: int | None = None,
        fps: int = 10,
        connect_timeout_s: float = 2.0,
        read_timeout_s: float = 2.0,
        retries: int = 2,
        backoff_s: float = 0.1,
        clock: Clock | None = None,
        camera: int = 1,
    ) -> None:
        parts = urlsplit(url)
        if parts.scheme not in ("http", "https") or not parts.hostname:
            raise CameraError(f"camera URL {url!r} is not http://host[:port]")
        if parts.username or parts.password:
            raise CameraError("camera URL must not carry credentials (use user/password_env)")
        if mode not in MODES:
            raise CameraError(f"camera mode {mode!r} is not one of {', '.join(MODES)}")
        m = re.fullmatch(r"(\d+)x(\d+)", resolution)
        if not m:
            raise CameraError(f"camera resolution {resolution!r} is not like 160x120")
        self.base_url = url.rstrip("/")
        self.host = parts.netloc
        self.user = user
        self._password = Secret(password) if password is not None else None
        self.password_env = password_env
        self.resolution = resolution
        self.size = (int(m.group(1)), int(m.group(2)))
        self.mode = mode
        self.compression = compression
        self.fps = fps
        self.timeout = (connect_timeout_s, read_timeout_s)
        self.retries = retries
        self.backoff_s = backoff_s
        self.clock: Clock = clock or WallClock()
        self.camera = camera
        self.auth_scheme = "none"
        self.reported_size: tuple[int, int] | None = None
        self.last_latency_s: float | None = None
        self._auth: AuthBase | None = None
        self._session = requests.Session()
        self._session.headers["User-Agent"] = "gridbt-vapix"
        self._stream: requests.Response | None = None
        self._mjpeg: MjpegReader | None = None
        self._seq = 0
        self._closed = False
        try:
            self._check_size()
        except BaseException:
            self.close()
            raise

    def __repr__(self) -> str:
        return (f"VapixCamera({self.base_url!r}, user={self.user!r}, password=***, "
                f"mode={self.mode!r}, resolution={self.resolution!r})")

    # -- HTTP with auth negotiation and retries --
    def _params(self, extra: Mapping[str, str | int | float] | None = None
                ) -> dict[str, str | int | float]:
        params: dict[str, str | int | float] = {"resolution": self.resolution,
                                                 "camera": self.camera}
        if self.compression is not None and self.mode != "bmp":
            params["compression"] = self.compression
        params.update(extra or {})
        return params

    def _negotiate(self, resp: requests.Response, path: str) -> None:
        """Pick Basic or Digest from a 401, or fail with what to fix."""
        challenge = resp.headers.get("WWW-Authenticate", "")
        resp.close()
        scheme = challenge.split(" ", 1)[0].lower()
        if self._auth is not None:
            raise CameraError(f"camera at {self.host} refused the credentials for user "
                              f"{self.user!r} (HTTP 401 on {path})")
        if scheme not in ("basic", "digest"):
            raise CameraError(f"camera at {self.host} asks for an unsupported authentication "
                              f"({challenge.split(' ', 1)[0] or 'no WWW-Authenticate header'})")
        if not self.user or self._password is None:
            where = f"the environment variable {self.password_env}" if self.password_env \
                else "a password"
            raise CameraError(f"camera at {self.host} asks for credentials ({scheme.title()}); "
                              f"set hardware.camera.user and {where}")
        cls = HTTPDigestAuth if scheme == "digest" else HTTPBasicAuth
        self._auth = cls(self.user, self._password.reveal())
        self.auth_scheme = scheme

    def get(self, path: str, params: Mapping[str, str | int | float] | None = None,
            stream: bool = False) -> requests.Response:
        """GET with auth negotiation and bounded retries; returns a 200 response."""
        attempts, last = 0, ""
        negotiated = False
        while True:
            try:
                resp = self._session.get(self.base_url + path, params=params, auth=self._auth,
                                         timeout=self.timeout, stream=stream)
                if resp.status_code == 401 and not negotiated:
                    self._negotiate(resp, path)
                    negotiated = True
                    continue
                if resp.status_code in (401, 403):
                    resp.close()
                    raise CameraError(f"camera at {self.host} refused the credentials for user "
                                      f"{self.user!r} (HTTP {resp.status_code} on {path})")
                if resp.status_code >= 500:
                    resp.close()
                    raise _Retry(f"HTTP {resp.status_code}")
                if resp.status_code != 200:
                    resp.close()
                    raise CameraError(f"camera at {self.host} answered {path} with HTTP "
                                      f"{resp.status_code} (expected 200)")
                return resp
            except requests.Timeout:
                last = (f"no answer within {self.timeout[0]:g} s (connect) / "
                        f"{self.timeout[1]:g} s (read)")
            except requests.ConnectionError as exc:
                last = f"cannot connect ({_short(exc)})"
            except requests.RequestException as exc:
                last = f"request failed ({_short(exc)})"
            except _Retry as exc:
                last = str(exc)
            attempts += 1
            if attempts > self.retries:
                raise CameraError(f"camera at {self.host}: {path} failed after {attempts} "
                                  f"attempt{'s' if attempts > 1 else ''}: {last}")
            time.sleep(self.backoff_s * (2 ** (attempts - 1)))

    @staticmethod
    def _error_body(resp: requests.Response, body: bytes) -> str | None:
        """The first line of a `# Error` body, if that is what came."""
        text = body[:200].lstrip()
        if text.startswith(b"#") and b"error" in text[:20].lower():
            return text.splitlines()[0].decode("latin-1").strip()
        return None

    def _check_size(self) -> None:
        """Ask the camera which size it delivers at our resolution; refuse a mismatch."""
        try:
            resp = self.get(IMAGESIZE_PATH, {"resolution": self.resolution, "camera": self.camera})
            body = resp.content
        except CameraError as exc:
            if "HTTP 404" not in str(exc):
                raise
            self._check_param()
            return
        err = self._error_body(resp, body)
        if err:
            raise CameraError(f"camera at {self.host} cannot deliver {self.resolution}: {err}")
        w, h = _WIDTH.search(body), _HEIGHT.search(body)
        if not (w and h):
            raise CameraError(f"camera at {self.host}: {IMAGESIZE_PATH} answered "
                              f"{body[:60]!r}, expected 'image width = …' lines")
        self.reported_size = (int(w.group(1)), int(h.group(1)))
        if self.reported_size != self.size:
            raise CameraError(
                f"camera at {self.host} delivers {self.reported_size[0]}x{self.reported_size[1]} "
                f"when asked for {self.resolution}; the calibration is for {self.resolution}")

    def _check_param(self) -> None:
        """Older firmware: read Properties.Image.Resolution and check ours is offered."""
        group = "Properties.Image.Resolution"
        resp = self.get(PARAM_PATH, {"action": "list", "group": group})
        body = resp.content
        err = self._error_body(resp, body)
        if err:
            raise CameraError(f"camera at {self.host}: {PARAM_PATH} group {group}: {err}")
        m = re.search(rb"Resolution\s*=\s*([^\r\n]*)", body)
        if not m:
            raise CameraError(f"camera at {self.host}: {PARAM_PATH} answered {body[:60]!r}, "
                              f"expected root.{group}=…")
        offered = [r.strip() for r in m.group(1).decode("latin-1").split(",") if r.strip()]
        if self.resolution not in offered:
            raise CameraError(f"camera at {self.host} does not offer {self.resolution} "
                              f"(offers {', '.join(offered) or 'nothing'})")
        self.reported_size = self.size

    # -- Camera protocol --
    def grab(self) -> Frame:
        """One frame at the configured resolution, stamped with the request time."""
        if self._closed:
            raise CameraError(f"camera at {self.host} is closed")
        if self.mode == "mjpeg":
            return self._grab_mjpeg()
        path = BMP_PATH if self.mode == "bmp" else JPEG_PATH
        kind = "bmp" if self.mode == "bmp" else "jpeg"
        attempts = 0
        while True:
            stamp = self.clock.now()
            t0 = time.monotonic()
            resp = self.get(path, self._params())
            body = resp.content
            try:
                img = self._decode(resp, body, kind, path)
            except _Retry as exc:
                attempts += 1
                if attempts > self.retries:
                    raise CameraError(
                        f"camera at {self.host}: {exc} ({attempts} attempts)") from None
                time.sleep(self.backoff_s * (2 ** (attempts - 1)))
                continue
            self.last_latency_s = time.monotonic() - t0
            self._seq += 1
            return Frame(image=img, stamp=stamp, seq=self._seq)

    def _decode(self, resp: requests.Response, body: bytes, kind: str, path: str) -> np.ndarray:
        ctype = resp.headers.get("Content-Type", "").split(";")[0].strip().lower()
        expected = ("image/bitmap", "image/bmp", "image/x-bmp") if kind == "bmp" \
            else ("image/jpeg", "image/jpg")
        if ctype not in expected:
            err = self._error_body(resp, body)
            if err:
                raise CameraError(f"camera at {self.host} answered {path} with an error: {err}")
            raise CameraError(f"camera at {self.host} sent {ctype or 'no content type'} for "
                              f"{path}, expected {expected[0]}")
        img = decode_image(body, kind)
        if img is None:
            raise _Retry(f"corrupt {kind.upper()} image ({len(body)} bytes) from {path}")
        return self._image_of_size(img)

    def _image_of_size(self, img: np.ndarray) -> np.ndarray:
        """The image, or CameraError when it is not the configured resolution."""
        h, w = img.shape[:2]
        if (w, h) != self.size:
            raise CameraError(f"camera at {self.host} sent a {w}x{h} image, expected "
                              f"{self.resolution}")
        return img

    def _grab_mjpeg(self) -> Frame:
        attempts = 0
        while True:
            try:
                if self._mjpeg is None:
                    self._open_stream()
                assert self._mjpeg is not None
                t0 = time.monotonic()
                stamp, headers, body = self._mjpeg.next_part(self.clock)
                img = self._decode_part(headers, body)
                self.last_latency_s = time.monotonic() - t0
                self._seq += 1
                return Frame(image=img, stamp=stamp, seq=self._seq)
            except (_Retry, requests.RequestException, urllib3.exceptions.HTTPError, OSError,
                    EOFError) as exc:
                self._close_stream()
                attempts += 1
                reason = str(exc) if isinstance(exc, _Retry | EOFError) else _short(exc)
                if attempts > self.retries:
                    raise CameraError(f"camera at {self.host}: MJPEG stream failed after "
                                      f"{attempts} attempts: {reason}") from None
                time.sleep(self.backoff_s * (2 ** (attempts - 1)))

    def _open_stream(self) -> None:
        resp = self.get(MJPEG_PATH, self._params({"fps": self.fps}), stream=True)
        ctype = resp.headers.get("Content-Type", "")
        m = re.search(r'boundary\s*=\s*"?([^";,\s]+)"?', ctype, re.IGNORECASE)
        if not ctype.lower().startswith("multipart/") or not m:
            resp.close()
            raise CameraError(f"camera at {self.host} sent {ctype or 'no content type'} for "
                              f"{MJPEG_PATH}, expected multipart/x-mixed-replace;boundary=…")
        self._stream = resp
        self._mjpeg = MjpegReader(resp.raw, m.group(1))

    def _decode_part(self, headers: Mapping[str, str], body: bytes) -> np.ndarray:
        ctype = headers.get("content-type", "image/jpeg").split(";")[0].strip().lower()
        if ctype not in ("image/jpeg", "image/jpg"):
            raise CameraError(f"camera at {self.host}: MJPEG part is {ctype}, expected image/jpeg")
        img = decode_image(body, "jpeg")
        if img is None:
            raise _Retry(f"corrupt JPEG part ({len(body)} bytes)")
        return self._image_of_size(img)

    def _close_stream(self) -> None:
        if self._stream is not None:
            try:
                self._stream.close()
            except Exception:  # noqa: BLE001 - closing a broken stream must not mask the cause
                pass
        self._stream, self._mjpeg = None, None

    def close(self) -> None:
        """Close the stream and the session (idempotent)."""
        self._closed = True
        self._close_stream()
        self._session.close()

    def __enter__(self) -> VapixCamera:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class MjpegReader:
    """Splits a multipart/x-mixed-replace byte stream into parts (with or without
    Content-Length); the boundary comes from the response's Content-Type."""

    def __init__(self, raw: object, boundary: str, chunk: int = 8192) -> None:
        self._raw = raw
        b = boundary.encode("latin-1")
        self._delims = (b"--" + b, b) if not b.startswith(b"--") else (b, b"--" + b)
        self._buf = bytearray()
        self._chunk = chunk

    def _fill(self) -> None:
        read1 = getattr(self._raw, "read1", None)
        data = read1(self._chunk) if read1 else self._raw.read(self._chunk)  # type: ignore[attr-defined]
        if not data:
            raise EOFError("the camera closed the MJPEG stream")
        self._buf += data

    def _line(self) -> bytes:
        while True:
            i = self._buf.find(b"\n")
            if i >= 0:
                line = bytes(self._buf[: i + 1])
                del self._buf[: i + 1]
                return line
            if len(self._buf) > 65536:
                raise EOFError("no line break in 64 KiB of MJPEG stream")
            self._fill()

    def next_part(self, clock: Clock) -> tuple[float, dict[str, str], bytes]:
        """(arrival stamp, lower-case headers, body) of the next part."""
        while True:
            line = self._line().strip()
            if line in self._delims:
                break
            if any(line == d + b"--" for d in self._delims):
                raise EOFError("the camera ended the MJPEG stream")
        stamp = clock.now()
        headers: dict[str, str] = {}
        while True:
            line = self._line()
            if not line.strip():
                break
            k, _, v = line.decode("latin-1").partition(":")
            headers[k.strip().lower()] = v.strip()
        if "content-length" in headers and headers["content-length"].isdigit():
            n = int(headers["content-length"])
            while len(self._buf) < n:
                self._fill()
            body = bytes(self._buf[:n])
            del self._buf[:n]
            return stamp, headers, body
        marks = [b"\r\n" + d for d in self._delims] + [b"\n" + d for d in self._delims]
        start = 0
        while True:
            hits = [i for i in (self._buf.find(m, start) for m in marks) if i >= 0]
            if hits:
                i = min(hits)
                body = bytes(self._buf[:i])
                del self._buf[:i]
                return stamp, headers, body
            start = max(0, len(self._buf) - 80)
            if len(self._buf) > 16 * 1024 * 1024:
                raise EOFError("MJPEG part larger than 16 MiB without a boundary")
            self._fill()


class LatestFrameCamera:
    """Wraps a blocking Camera: a background thread keeps grabbing, `grab()` returns the
    newest frame at once (blocking only for the first, up to `first_timeout_s`) and
    re-raises the background thread's error."""

    def __init__(self, camera: object, first_timeout_s: float = 5.0) -> None:
        self.camera = camera
        self.first_timeout_s = first_timeout_s
        self._frame: Frame | None = None
        self._error: BaseException | None = None
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self.frames = 0
        self._thread = threading.Thread(target=self._run, name="latest-frame", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                frame = self.camera.grab()  # type: ignore[attr-defined]
            except BaseException as exc:  # noqa: BLE001 - handed to the caller of grab()
                with self._cond:
                    self._error = exc if not self._stop.is_set() else None
                    self._cond.notify_all()
                return
            with self._cond:
                self._frame = frame
                self.frames += 1
                self._cond.notify_all()

    def grab(self) -> Frame:
        """The newest frame; raises the grabber's error, or CameraError if frame one is late."""
        with self._cond:
            if self._error is None and self._frame is None:
                self._cond.wait_for(lambda: self._frame is not None or self._error is not None,
                                    timeout=self.first_timeout_s)
            if self._error is not None:
                raise self._error
            if self._frame is None:
                raise CameraError(f"no frame from the camera within {self.first_timeout_s:g} s")
            return self._frame

    def close(self) -> None:
        """Stop the grabber and close the camera."""
        self._stop.set()
        close = getattr(self.camera, "close", None)
        self._thread.join(timeout=0.5)
        if close:
            close()
        self._thread.join(timeout=5.0)

    def __enter__(self) -> LatestFrameCamera:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
