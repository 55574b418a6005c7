"""A multipart/x-mixed-replace (MJPEG) stream split into parts, held against bad input.

The boundary comes from the response's Content-Type; parts may lack Content-Length. A
part is capped at the same `MAX_FRAME_BYTES` whether its length is announced or found by
the next boundary; a header line is at most 8 KiB and a part has at most 64 headers; a
Content-Length that is not a number, and a stream that ends or stalls past the frame's
deadline, are `FrameMissed` errors naming the cause (the caller reopens the stream).
"""

from __future__ import annotations

import time
from typing import Any

from gridbt.hw.drivers.images import MAX_FRAME_BYTES, FrameMissed, content_length
from gridbt.hw.interfaces import Clock

MAX_LINE = 8192
MAX_HEADERS = 64
MAX_PREAMBLE = 65536


class MjpegReader:
    """Reads parts from a raw byte stream (anything with read1 or read)."""

    def __init__(self, raw: Any, boundary: str, chunk: int = 8192) -> None:
        self._raw = raw
        b = boundary.encode("latin-1", "replace")
        self._delims = (b"--" + b, b) if not b.startswith(b"--") else (b, b"--" + b)
        self._marks = [p + d for d in self._delims for p in (b"\r\n", b"\n")]
        self._buf = bytearray()
        self._chunk = chunk
        self._deadline = float("inf")

    def _fill(self) -> None:
        if time.monotonic() > self._deadline:
            raise FrameMissed("MJPEG part not complete by its deadline")
        read1 = getattr(self._raw, "read1", None)
        data = read1(self._chunk) if read1 else self._raw.read(self._chunk)
        if not data:
            raise FrameMissed("the camera closed the MJPEG stream")
        self._buf += data

    def _line(self, limit: int = MAX_LINE) -> bytes:
        start = 0
        while True:
            i = self._buf.find(b"\n", start)
            if i >= 0:
                if i >= limit:
                    raise FrameMissed(f"MJPEG header line longer than {limit} bytes")
                line = bytes(self._buf[: i + 1])
                del self._buf[: i + 1]
                return line
            if len(self._buf) > limit:
                raise FrameMissed(f"no line break in {limit} bytes of the MJPEG stream")
            start = len(self._buf)
            self._fill()

    def next_part(self, clock: Clock, deadline: float | None = None
                  ) -> tuple[float, dict[str, str], bytes]:
        """(arrival stamp, lower-case headers, body) of the next part, by the monotonic
        `deadline` if given."""
        self._deadline = float("inf") if deadline is None else deadline
        skipped = 0
        while True:
            line = self._line(MAX_PREAMBLE).strip()
            if line in self._delims:
                break
            if any(line == d + b"--" for d in self._delims):
                raise FrameMissed("the camera ended the MJPEG stream")
            skipped += len(line)
            if skipped > MAX_PREAMBLE:
                raise FrameMissed(f"no MJPEG boundary in {MAX_PREAMBLE} bytes")
        stamp = clock.now()
        headers: dict[str, str] = {}
        while True:
            line = self._line()
            if not line.strip():
                break
            if len(headers) >= MAX_HEADERS:
                raise FrameMissed(f"MJPEG part with more than {MAX_HEADERS} header lines")
            k, sep, v = line.decode("latin-1").partition(":")
            if not sep or not k.strip():
                raise FrameMissed(f"malformed MJPEG part header {line[:40]!r}")
            headers[k.strip().lower()] = v.strip()
        n = content_length(headers.get("content-length"), "MJPEG part")
        if n is not None:
            while len(self._buf) < n:
                self._fill()
            body = bytes(self._buf[:n])
            del self._buf[:n]
            return stamp, headers, body
        start = 0
        while True:
            hits = [i for i in (self._buf.find(m, start) for m in self._marks) if i >= 0]
            if hits:
                i = min(hits)
                body = bytes(self._buf[:i])
                del self._buf[:i]
                return stamp, headers, body
            if len(self._buf) > MAX_FRAME_BYTES:
                raise FrameMissed(f"MJPEG part larger than {MAX_FRAME_BYTES // (1024 * 1024)} "
                                  "MiB without a boundary")
            start = max(0, len(self._buf) - 80)
            self._fill()
