"""Camera bytes → images, held against bad input: bounded sizes, dimensions checked in the
header before any decoder sees the pixels, and only frames that decode whole.

Used by every camera adapter (VAPIX snapshots and MJPEG parts, a Robotino 4's /cam0):

- a body or MJPEG part may not exceed `MAX_FRAME_BYTES` (announced or read);
- a JPEG's size comes from its header (libjpeg-turbo via simplejpeg) and a BMP's from its
  54-byte header; anything wider or taller than `MAX_SIDE_PX`, or not the size the
  calibration needs, is refused before decoding;
- a JPEG must decode without a single libjpeg warning (strict): a truncated or spliced
  frame with intact start and end markers is rejected, not shown;
- a BMP is 24- or 32-bit uncompressed, its rows read with numpy (bottom-up unless the
  height is negative).

`FrameMissed` means "no usable frame this time, the next may be fine" (a timeout, a 5xx,
a corrupt image); other CameraErrors will not get better by retrying.
"""

from __future__ import annotations

import re
import struct
import time
from typing import Any

import numpy as np
import requests
import simplejpeg
import urllib3

from gridbt.errors import CameraError

MAX_FRAME_BYTES = 16 * 1024 * 1024
MAX_SIDE_PX = 4096
_CHUNK = 65536


class FrameMissed(CameraError):
    """This frame could not be had (deadline, server error, corrupt data); retrying may help."""


class CorruptFrame(FrameMissed):
    """The bytes came but are not a whole image."""


def content_length(value: str | None, what: str) -> int | None:
    """A Content-Length header as a number within the frame cap; None when absent."""
    if value is None:
        return None
    text = value.strip()
    if not re.fullmatch(r"[0-9]{1,12}", text):  # ASCII digits only ('²' is a digit to Python)
        raise FrameMissed(f"{what} has a malformed Content-Length {text[:20]!r}")
    n = int(text)
    if n > MAX_FRAME_BYTES:
        raise FrameMissed(f"{what} announces {n} bytes, more than the "
                          f"{MAX_FRAME_BYTES // (1024 * 1024)} MiB a frame may have")
    return n


def read_body(raw: Any, deadline: float, length: int | None, what: str,
              cap: int = MAX_FRAME_BYTES) -> bytes:
    """Read a response body in chunks until EOF or `length`, within `cap` bytes and by the
    monotonic `deadline` (checked between chunks, so a trickle cannot stretch it)."""
    if length is not None and length > cap:
        raise FrameMissed(f"{what} announces {length} bytes, more than the {cap} expected")
    out = bytearray()
    read1 = getattr(raw, "read1", None)
    while length is None or len(out) < length:
        if time.monotonic() > deadline:
            raise FrameMissed(f"{what} not complete by its deadline ({len(out)} bytes so far)")
        want = _CHUNK if length is None else min(_CHUNK, length - len(out))
        chunk = read1(want) if read1 else raw.read(want)
        if not chunk:
            if length is not None:
                raise CorruptFrame(f"{what} ended after {len(out)} of {length} bytes")
            break
        out += chunk
        if len(out) > cap:
            raise FrameMissed(f"{what} is larger than the {cap} bytes expected")
    return bytes(out)


def read_whole(resp: Any, deadline: float, what: str, cap: int = MAX_FRAME_BYTES) -> bytes:
    """The body of a streamed `requests` response (see read_body). When it came whole the
    connection goes back to the session's pool (kept alive); otherwise it is closed."""
    ok = False
    try:
        n = content_length(resp.headers.get("Content-Length"), what)
        try:
            body = read_body(resp.raw, deadline, n, what, cap)
        except (OSError, urllib3.exceptions.HTTPError, requests.RequestException) as exc:
            raise FrameMissed(f"{what}: the connection failed while reading "
                              f"({type(exc).__name__})") from None
        ok = True
        return body
    finally:
        if ok:
            resp.raw.release_conn()
        else:
            resp.close()


def image_size(body: bytes, kind: str) -> tuple[int, int]:
    """(width, height) from a JPEG's or BMP's header; CorruptFrame when there is none."""
    if kind == "jpeg":
        if not body.startswith(b"\xff\xd8"):
            raise CorruptFrame(f"not a JPEG ({len(body)} bytes, no start marker)")
        try:
            height, width, _, _ = simplejpeg.decode_jpeg_header(body)
        except Exception as exc:  # noqa: BLE001 - the decoder's own error, whatever its type
            raise CorruptFrame(f"corrupt JPEG header ({len(body)} bytes): {exc}") from None
        return int(width), int(height)
    if len(body) < 54 or body[:2] != b"BM":
        raise CorruptFrame(f"not a BMP ({len(body)} bytes)")
    width, height = struct.unpack_from("<ii", body, 18)
    return width, abs(height)


def decode_image(body: bytes, kind: str, expect: tuple[int, int] | None = None) -> np.ndarray:
    """JPEG or BMP bytes → an HxWx3 BGR image that decoded whole.

    CorruptFrame for truncated, spliced or malformed data and for absurd dimensions;
    CameraError (not worth a retry) when the image is well formed but not `expect` in size
    or in a BMP format a camera does not send.
    """
    if kind == "jpeg":
        body = body.rstrip(b"\r\n")
    if len(body) > MAX_FRAME_BYTES:
        raise FrameMissed(f"image of {len(body)} bytes is larger than the frame cap")
    w, h = image_size(body, kind)
    if not (0 < w <= MAX_SIDE_PX and 0 < h <= MAX_SIDE_PX):
        raise CorruptFrame(f"{kind.upper()} header says {w}x{h} pixels (at most "
                           f"{MAX_SIDE_PX}x{MAX_SIDE_PX})")
    if expect is not None and (w, h) != tuple(expect):
        raise CameraError(f"the camera sent a {w}x{h} image, expected {expect[0]}x{expect[1]}")
    if kind == "jpeg":
        try:
            img = simplejpeg.decode_jpeg(body, colorspace="BGR", strict=True)
        except Exception as exc:  # noqa: BLE001 - libjpeg's warnings and errors alike
            raise CorruptFrame(f"corrupt JPEG ({len(body)} bytes): {exc}") from None
        if img.ndim != 3 or img.shape[:2] != (h, w):
            raise CorruptFrame(f"JPEG decoded to {img.shape}, header said {w}x{h}")
        result: np.ndarray = img
        return result
    return _decode_bmp(body, w, h)


def _decode_bmp(body: bytes, w: int, h: int) -> np.ndarray:
    declared, = struct.unpack_from("<I", body, 2)
    offset, dib = struct.unpack_from("<II", body, 10)
    height = struct.unpack_from("<i", body, 22)[0]
    planes, bits, compression = struct.unpack_from("<HHI", body, 26)
    if dib < 40 or planes != 1 or bits not in (24, 32) or compression not in (0, 3):
        raise CameraError(f"unsupported BMP ({bits} bits per pixel, compression {compression});"
                          " a VAPIX bitmap is 24-bit uncompressed")
    step = bits // 8
    stride = (w * step + 3) // 4 * 4
    if offset < 54 or declared > len(body) or offset + stride * h > len(body):
        raise CorruptFrame(f"truncated BMP: {len(body)} bytes for {w}x{h} at {bits} bits")
    rows = np.frombuffer(body, np.uint8, count=stride * h, offset=offset).reshape(h, stride)
    img = rows[:, : w * step].reshape(h, w, step)[:, :, :3]
    if height > 0:
        img = img[::-1]
    return np.ascontiguousarray(img)


def discard(resp: Any) -> None:
    """Read away a small unwanted body (a 401 page) so the connection stays kept alive;
    close it instead when the body is large or slow."""
    try:
        read_whole(resp, time.monotonic() + 0.5, "an answer", 65536)
    except FrameMissed:
        pass
