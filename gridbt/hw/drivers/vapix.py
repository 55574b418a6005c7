"""The AXIS camera over VAPIX HTTP: an MJPEG stream (the default) or snapshots (BMP, JPEG).

Axis advises single snapshots only below one frame per second, and bitmap support depends
on the model, so `mode` defaults to `mjpeg`: `/axis-cgi/mjpg/video.cgi` at the calibrated
resolution and the control rate (`fps`; VAPIX 2 cameras, such as the AXIS 207W on 4.x
firmware, take it as `req_fps`: the driver asks `Properties.API.HTTP.Version` and, when
that group is missing, takes a camera without imagesize.cgi for VAPIX 2).

Endpoints: `/axis-cgi/jpg/image.cgi` and `/axis-cgi/bitmap/image.bmp` (snapshots),
`/axis-cgi/mjpg/video.cgi` (multipart/x-mixed-replace; the boundary from the header),
`/axis-cgi/imagesize.cgi` (`image width = 160` lines) and, on older firmware,
`/axis-cgi/param.cgi?action=list&group=Properties.Image.Resolution`; a failure may come
as 200 with a `# Error: …` body.

Auth follows the first 401: Digest when offered, Basic only over https unless allowed
(gridbt/hw/drivers/auth.py); the password is handed in by the caller and never printed, logged or
put in a message. Every frame has a total deadline (`frame_timeout_s`), retries and
backoff included, checked between received chunks so a camera that trickles its bytes
still fails in time; 401/403, 404, wrong content types and `# Error` bodies fail at
once. Bodies are capped and decoded only when whole (gridbt/hw/drivers/images.py). Frames carry
the request time.
"""

from __future__ import annotations

import re
import time
from collections.abc import Mapping
from typing import Any
from urllib.parse import urlsplit

import numpy as np
import requests
import urllib3
from requests.auth import AuthBase

from gridbt.errors import CameraError
from gridbt.hw.drivers.auth import Secret, choose_auth, redact_url
from gridbt.hw.drivers.images import CorruptFrame, FrameMissed, decode_image, discard, read_whole
from gridbt.hw.drivers.mjpeg import MjpegReader
from gridbt.hw.interfaces import Clock, Frame, WallClock

JPEG_PATH = "/axis-cgi/jpg/image.cgi"
BMP_PATH = "/axis-cgi/bitmap/image.bmp"
MJPEG_PATH = "/axis-cgi/mjpg/video.cgi"
IMAGESIZE_PATH = "/axis-cgi/imagesize.cgi"
PARAM_PATH = "/axis-cgi/param.cgi"
MODES = ("bmp", "jpeg", "mjpeg")

_WIDTH = re.compile(rb"width\s*=\s*(\d{1,6})", re.IGNORECASE)
_HEIGHT = re.compile(rb"height\s*=\s*(\d{1,6})", re.IGNORECASE)
_TEXT_CAP = 65536


def short_reason(exc: BaseException) -> str:
    """The gist of a requests/urllib3 error, without the long connection-pool text."""
    text = str(exc)
    for needle, gist in (("refused", "connection refused"), ("timed out", "timed out"),
                         ("Name or service not known", "unknown host"),
                         ("reset by peer", "connection reset")):
        if needle in text:
            return gist
    m = re.search(r"\(Caused by (\w+)\(", text)
    return m.group(1) if m else type(exc).__name__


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
        mode: str = "mjpeg",
        compression: int | None = None,
        fps: int = 10,
        connect_timeout_s: float = 2.0,
        read_timeout_s: float = 2.0,
        frame_timeout_s: float = 2.0,
        retries: int = 2,
        backoff_s: float = 0.1,
        allow_basic: bool = False,
        clock: Clock | None = None,
        camera: int = 1,
    ) -> None:
        try:
            parts = urlsplit(url)
            hostname, userinfo = parts.hostname, "@" in parts.netloc
            parts.port  # noqa: B018 - a malformed port raises ValueError here
        except ValueError:
            raise CameraError(f"camera URL {redact_url(url)!r} is not http://host[:port]"
                              ) from None
        if userinfo:
            raise CameraError("camera URL must not carry credentials (use user/password_env)")
        if parts.scheme not in ("http", "https") or not hostname:
            raise CameraError(f"camera URL {redact_url(url)!r} is not http://host[:port]")
        if mode not in MODES:
            raise CameraError(f"camera mode {mode!r} is not one of {', '.join(MODES)}")
        m = re.fullmatch(r"(\d{1,5})x(\d{1,5})", resolution)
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
        self.frame_timeout_s = frame_timeout_s
        self.retries = retries
        self.backoff_s = backoff_s
        self.allow_basic = allow_basic
        self.clock: Clock = clock or WallClock()
        self.camera = camera
        self.auth_scheme = "none"
        self.reported_size: tuple[int, int] | None = None
        #: the VAPIX version the camera speaks (2 or 3), asked before the stream opens
        self.vapix_version: int | None = None
        self._no_imagesize = False
        self.last_latency_s: float | None = None
        self.corrupt_frames = 0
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

    # -- HTTP with auth negotiation, retries and a deadline --
    def _params(self, extra: Mapping[str, object] | None = None) -> dict[str, object]:
        params: dict[str, object] = {"resolution": self.resolution, "camera": self.camera}
        if self.compression is not None and self.mode != "bmp":
            params["compression"] = self.compression
        params.update(extra or {})
        return params

    def _negotiate(self, resp: requests.Response, path: str) -> None:
        """Pick the strongest scheme the 401 offers, or fail with what to fix."""
        challenge = resp.headers.get("WWW-Authenticate", "")
        discard(resp)
        if self._auth is not None:
            raise CameraError(f"camera at {self.host} refused the credentials for user "
                              f"{self.user!r} (HTTP 401 on {path})")
        self.auth_scheme, self._auth = choose_auth(
            challenge, user=self.user, password=self._password, url=self.base_url,
            allow_basic=self.allow_basic, password_env=self.password_env)

    def get(self, path: str, params: Mapping[str, Any] | None = None, stream: bool = False,
            deadline: float | None = None) -> requests.Response:
        """GET with auth negotiation and bounded retries by the monotonic `deadline`
        (default: `frame_timeout_s` from now); returns a 200 response. FrameMissed when
        the retries or the deadline run out, CameraError when retrying cannot help."""
        deadline = time.monotonic() + self.frame_timeout_s if deadline is None else deadline
        attempts, last = 0, ""
        negotiated = False
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise FrameMissed(f"camera at {self.host}: {path} not answered within "
                                  f"{self.frame_timeout_s:g} s" + (f" ({last})" if last else ""))
            timeout = (min(self.timeout[0], remaining), min(self.timeout[1], remaining))
            try:
                resp = self._session.get(self.base_url + path, params=params, auth=self._auth,
                                         timeout=timeout, stream=stream)
                if resp.status_code == 401 and not negotiated:
                    self._negotiate(resp, path)
                    negotiated = True
                    continue
                if resp.status_code in (401, 403):
                    discard(resp)
                    raise CameraError(f"camera at {self.host} refused the credentials for user "
                                      f"{self.user!r} (HTTP {resp.status_code} on {path})")
                if resp.status_code >= 500:
                    discard(resp)
                    raise FrameMissed(f"HTTP {resp.status_code}")
                if resp.status_code != 200:
                    discard(resp)
                    raise CameraError(f"camera at {self.host} answered {path} with HTTP "
                                      f"{resp.status_code} (expected 200)")
                return resp
            except requests.Timeout:
                last = (f"no answer within {timeout[0]:g} s (connect) / "
                        f"{timeout[1]:g} s (read)")
            except requests.ConnectionError as exc:
                last = f"cannot connect ({short_reason(exc)})"
            except requests.RequestException as exc:
                last = f"request failed ({short_reason(exc)})"
            except FrameMissed as exc:
                last = str(exc)
            attempts += 1
            if attempts > self.retries:
                raise FrameMissed(f"camera at {self.host}: {path} failed after {attempts} "
                                  f"attempt{'s' if attempts > 1 else ''}: {last}")
            time.sleep(max(0.0, min(self.backoff_s * (2 ** (attempts - 1)),
                                    deadline - time.monotonic())))

    def _text(self, path: str, params: Mapping[str, Any]) -> tuple[requests.Response, bytes]:
        """A small text answer, read within the frame deadline and a 64 KiB cap."""
        deadline = time.monotonic() + self.frame_timeout_s
        resp = self.get(path, params, stream=True, deadline=deadline)
        return resp, read_whole(resp, deadline, f"{path} answer", _TEXT_CAP)

    @staticmethod
    def _error_body(body: bytes) -> str | None:
        """The first line of a `# Error` body, if that is what came."""
        text = body[:200].lstrip()
        if text.startswith(b"#") and b"error" in text[:20].lower():
            return text.splitlines()[0].decode("latin-1").strip()
        return None

    def _check_size(self) -> None:
        """Ask the camera which size it delivers at our resolution; refuse a mismatch."""
        try:
            _, body = self._text(IMAGESIZE_PATH, {"resolution": self.resolution,
                                                  "camera": self.camera})
        except CameraError as exc:
            if "HTTP 404" not in str(exc):
                raise
            self._no_imagesize = True   # older firmware (VAPIX 2)
            self._check_param()
            return
        err = self._error_body(body)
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
        _, body = self._text(PARAM_PATH, {"action": "list", "group": group})
        err = self._error_body(body)
        if err:
            raise CameraError(f"camera at {self.host}: {PARAM_PATH} group {group}: {err}")
        m = re.search(rb"Resolution\s*=\s*([^\r\n]*)", body)
        if not m:
            raise CameraError(f"camera at {self.host}: {PARAM_PATH} answered {body[:60]!r}, "
                              f"expected root.{group}=…")
        offered = [r.strip() for r in m.group(1).decode("latin-1").split(",") if r.strip()]
        if self.resolution not in offered:
            raise CameraError(f"camera at {self.host} does not offer {self.resolution} "
                              f"(offers {', '.join(offered[:20]) or 'nothing'})")
        self.reported_size = self.size

    # -- Camera protocol --
    def grab(self) -> Frame:
        """One frame at the configured resolution, stamped with the request time, within
        `frame_timeout_s` whatever the camera does."""
        if self._closed:
            raise CameraError(f"camera at {self.host} is closed")
        deadline = time.monotonic() + self.frame_timeout_s
        if self.mode == "mjpeg":
            return self._grab_mjpeg(deadline)
        path = BMP_PATH if self.mode == "bmp" else JPEG_PATH
        kind = "bmp" if self.mode == "bmp" else "jpeg"
        attempts = 0
        while True:
            stamp = self.clock.now()
            t0 = time.monotonic()
            # get() has retried the request itself: what it raises is final
            resp = self.get(path, self._params(), stream=True, deadline=deadline)
            try:
                img = self._snapshot(resp, kind, path, deadline)
            except (requests.RequestException, urllib3.exceptions.HTTPError, OSError) as exc:
                problem: FrameMissed = FrameMissed(f"reading {path}: {short_reason(exc)}")
            except FrameMissed as exc:
                problem = exc
            else:
                self.last_latency_s = time.monotonic() - t0
                self._seq += 1
                return Frame(image=img, stamp=stamp, seq=self._seq)
            self.corrupt_frames += isinstance(problem, CorruptFrame)
            attempts += 1
            pause = self.backoff_s * (2 ** (attempts - 1))
            if attempts > self.retries or time.monotonic() + pause >= deadline:
                raise type(problem)(f"camera at {self.host}: no frame from {path} "
                                    f"({attempts} attempt{'s' if attempts > 1 else ''}): "
                                    f"{problem}") from None
            time.sleep(pause)

    def _snapshot(self, resp: requests.Response, kind: str, path: str,
                  deadline: float) -> np.ndarray:
        ctype = resp.headers.get("Content-Type", "").split(";")[0].strip().lower()
        expected = ("image/bitmap", "image/bmp", "image/x-bmp") if kind == "bmp" \
            else ("image/jpeg", "image/jpg")
        if ctype not in expected:
            body = read_whole(resp, deadline, f"{path} answer", _TEXT_CAP)
            err = self._error_body(body)
            if err:
                raise CameraError(f"camera at {self.host} answered {path} with an error: {err}")
            raise CameraError(f"camera at {self.host} sent {ctype or 'no content type'} for "
                              f"{path}, expected {expected[0]}")
        body = read_whole(resp, deadline, f"{kind.upper()} image from {path}")
        return self._decode(body, kind)

    def _decode(self, body: bytes, kind: str) -> np.ndarray:
        try:
            return decode_image(body, kind, self.size)
        except FrameMissed:
            raise
        except CameraError as exc:
            raise CameraError(f"camera at {self.host}: {exc}") from None

    def _grab_mjpeg(self, deadline: float) -> Frame:
        attempts = 0
        while True:
            try:
                if self._mjpeg is None:
                    self._open_stream(deadline)
                assert self._mjpeg is not None
                t0 = time.monotonic()
                stamp, headers, body = self._mjpeg.next_part(self.clock, deadline)
                img = self._decode_part(headers, body)
                self.last_latency_s = time.monotonic() - t0
                self._seq += 1
                return Frame(image=img, stamp=stamp, seq=self._seq)
            except (FrameMissed, requests.RequestException, urllib3.exceptions.HTTPError,
                    OSError) as exc:
                if isinstance(exc, CorruptFrame):
                    self.corrupt_frames += 1  # a bad part in a stream still in step
                else:
                    self._close_stream()
                attempts += 1
                reason = str(exc) if isinstance(exc, FrameMissed) else short_reason(exc)
                pause = self.backoff_s * (2 ** (attempts - 1))
                if attempts > self.retries or time.monotonic() + pause >= deadline:
                    cls = CorruptFrame if isinstance(exc, CorruptFrame) else FrameMissed
                    raise cls(f"camera at {self.host}: MJPEG stream failed after "
                              f"{attempts} attempts: {reason}") from None
                time.sleep(pause)

    def _api_version(self) -> int:
        """2 or 3: `Properties.API.HTTP.Version` when the camera lists it; without that
        group, 2 for a camera that has no imagesize.cgi either (older firmware), else 3."""
        if self.vapix_version is None:
            group = "Properties.API.HTTP.Version"
            _, body = self._text(PARAM_PATH, {"action": "list", "group": group})
            m = re.search(rb"Version\s*=\s*(\d+)", body)
            if m and not self._error_body(body):
                self.vapix_version = 2 if int(m.group(1)) <= 2 else 3
            else:
                self.vapix_version = 2 if self._no_imagesize else 3
        return self.vapix_version

    def _open_stream(self, deadline: float) -> None:
        rate = "req_fps" if self._api_version() == 2 else "fps"
        resp = self.get(MJPEG_PATH, self._params({rate: self.fps}), stream=True,
                        deadline=deadline)
        ctype = resp.headers.get("Content-Type", "")
        m = re.search(r'boundary\s*=\s*"?([^";,\s]{1,70})"?', ctype, re.IGNORECASE)
        if not ctype.lower().startswith("multipart/") or not m:
            resp.close()
            raise CameraError(f"camera at {self.host} sent {ctype[:60] or 'no content type'} "
                              f"for {MJPEG_PATH}, expected multipart/x-mixed-replace;boundary=…")
        self._stream = resp
        self._mjpeg = MjpegReader(resp.raw, m.group(1))

    def _decode_part(self, headers: Mapping[str, str], body: bytes) -> np.ndarray:
        ctype = headers.get("content-type", "image/jpeg").split(";")[0].strip().lower()
        if ctype not in ("image/jpeg", "image/jpg"):
            raise CameraError(f"camera at {self.host}: MJPEG part is {ctype[:40]}, expected "
                              "image/jpeg")
        return self._decode(body, "jpeg")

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
