"""`LatestFrameCamera`: a blocking camera grabbed in a background thread, so the tick never
waits for a capture.

`grab()` returns the newest good frame at once (blocking only for the first, up to
`first_timeout_s`). A frame that could not be had (`FrameMissed`: a deadline, a server
error, a corrupt image) is counted and the grabber tries again, the last good frame still
served; once no good frame has arrived for `max_age_s`, `grab()` raises, naming the last
problem. Any other error ends the grabber and is raised by every later `grab()`.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from gridbt.errors import CameraError
from gridbt.hw.drivers.images import CorruptFrame, FrameMissed
from gridbt.hw.interfaces import Frame


class LatestFrameCamera:
    """Wraps a blocking Camera; see the module doc."""

    def __init__(self, camera: Any, first_timeout_s: float = 5.0, max_age_s: float = 2.0,
                 retry_pause_s: float = 0.05) -> None:
        self.camera = camera
        self.first_timeout_s = first_timeout_s
        self.max_age_s = max_age_s
        self.retry_pause_s = retry_pause_s
        self._frame: Frame | None = None
        self._arrived = 0.0
        self._error: BaseException | None = None
        self._problem: str | None = None
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self.frames = 0
        self.missed = 0
        self.corrupt = 0
        self._thread = threading.Thread(target=self._run, name="latest-frame", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                frame = self.camera.grab()
            except FrameMissed as exc:
                with self._cond:
                    self.missed += 1
                    self.corrupt += isinstance(exc, CorruptFrame)
                    self._problem = str(exc)
                self._stop.wait(self.retry_pause_s)
                continue
            except BaseException as exc:  # noqa: BLE001 - handed to the caller of grab()
                with self._cond:
                    self._error = exc if not self._stop.is_set() else None
                    self._cond.notify_all()
                return
            with self._cond:
                self._frame = frame
                self._arrived = time.monotonic()
                self.frames += 1
                self._cond.notify_all()

    def _why(self) -> str:
        return f" (last: {self._problem})" if self._problem else ""

    def grab(self) -> Frame:
        """The newest good frame; raises the grabber's error, or CameraError when frame one
        is late or the newest frame is older than `max_age_s`."""
        with self._cond:
            if self._error is None and self._frame is None:
                self._cond.wait_for(lambda: self._frame is not None or self._error is not None,
                                    timeout=self.first_timeout_s)
            if self._error is not None:
                raise self._error
            if self._frame is None:
                raise CameraError(f"no frame from the camera within {self.first_timeout_s:g} s"
                                  + self._why())
            age = time.monotonic() - self._arrived
            if age > self.max_age_s:
                raise CameraError(f"no new frame from the camera for {age:.1f} s (at most "
                                  f"{self.max_age_s:g} s){self._why()}")
            if not self._thread.is_alive() and not self._stop.is_set():
                raise CameraError("the camera's grabber thread stopped" + self._why())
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
