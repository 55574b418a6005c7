"""`EA09Base`: a `Base` on the Robotino I/O board's serial port (a PC wired to the board),
held by the link keeper (`keeper.py`), a child process that zeroes the motors if gridbt
hangs or dies."""

from __future__ import annotations

import os
import select
import subprocess
import sys
import time

from gridbt.control.kinematics import DEFAULT_GEOMETRY, OmniGeometry
from gridbt.errors import BaseError
from gridbt.hw.drivers.boardbase import BoardBase
from gridbt.hw.drivers.ea09 import REPLY_LEN, FrameParser
from gridbt.hw.interfaces import Clock, Pose


class EA09Base(BoardBase):
    """A `Base` on the I/O board's serial port: one request/reply exchange per cycle.

    Behaviour (watchdog, silence, latched errors, odometry) is BoardBase's; this class is
    the transport. The port itself is held by the link keeper (`keeper.py`), a child
    process that repeats the newest request every cycle and sends zero when no request
    came for `hold_ms` or this process is gone: the board has no stop of its own.
    """

    def __init__(
        self,
        port: str,
        cycle_ms: float = 20.0,
        clock: Clock | None = None,
        *,
        baudrate: int = 115200,
        watchdog_ms: float = 250.0,
        silent_ms: float = 500.0,
        hold_ms: float = 500.0,
        geometry: OmniGeometry = DEFAULT_GEOMETRY,
        start_pose: Pose | None = None,
        digital_outputs: int = 0,
        ready_timeout_s: float = 15.0,
    ) -> None:
        super().__init__(cycle_ms=cycle_ms, clock=clock, watchdog_ms=watchdog_ms,
                         silent_ms=silent_ms, geometry=geometry, start_pose=start_pose,
                         digital_outputs=digital_outputs)
        self.port = port
        self.hold_ms = hold_ms
        self._parser = FrameParser(REPLY_LEN)
        self._bytes_in = 0
        self._keeper = _start_keeper(port, baudrate, cycle_ms, hold_ms, ready_timeout_s)
        assert self._keeper.stdin is not None and self._keeper.stdout is not None
        self._to_keeper = self._keeper.stdin.fileno()
        self._from_keeper = self._keeper.stdout.fileno()
        self._start(f"ea09 {port}")

    @property
    def link(self) -> str:
        """'I/O board on PORT'."""
        return f"I/O board on {self.port}"

    @property
    def keeper_pid(self) -> int:
        """The link keeper's process id."""
        return self._keeper.pid

    @property
    def bad_frames(self) -> int:
        """Replies dropped because their framing was wrong."""
        return self._parser.bad_frames

    def _silent_message(self) -> str:
        return (f"I/O board not responding on {self.port} for {self.silent_s * 1000:.0f} ms "
                f"(expected {REPLY_LEN}-byte REC…rec replies; got {self.frames_ok} valid, "
                f"{self._parser.bad_frames} bad frames, {self._bytes_in} bytes in all)")

    def _keeper_gone(self) -> BaseError:
        code = self._keeper.poll()
        how = "exited" if code is None or code >= 0 else f"was killed by signal {-code}"
        if code is not None and code > 0:
            how = f"exited with code {code}"
        return BaseError(f"I/O board port {self.port} failed: its link keeper {how}")

    def _exchange(self, request: bytes, deadline: float) -> bytes | None:
        try:
            os.write(self._to_keeper, request)
            while self.clock.now() < deadline and not self._stopping.is_set():
                wait = max(0.0, min(deadline - self.clock.now(), 0.05))
                ready, _, _ = select.select([self._from_keeper], [], [], wait)
                if not ready:
                    continue
                data = os.read(self._from_keeper, 4096)
                if not data:
                    raise self._keeper_gone()
                self._bytes_in += len(data)
                frames = self._parser.feed(data)
                if frames:
                    return frames[-1]
        except OSError:
            raise self._keeper_gone() from None
        return None

    def _send_final(self, request: bytes) -> None:
        try:
            os.write(self._to_keeper, request)
        except OSError:
            pass

    def _close_link(self) -> None:
        """Close the keeper's stdin (it sends zero and exits); wait for it, then reap."""
        for stream in (self._keeper.stdin, self._keeper.stdout):
            try:
                if stream is not None:
                    stream.close()
            except OSError:
                pass
        try:
            self._keeper.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            self._keeper.kill()
            self._keeper.wait(timeout=2.0)


def _start_keeper(port: str, baudrate: int, cycle_ms: float, hold_ms: float,
                  ready_timeout_s: float) -> subprocess.Popen[bytes]:
    """Start the link keeper on `port` and wait for its `ready` (or its reason)."""
    # the folder holding the gridbt package (gridbt/hw/drivers/ea09_serial.py: three up)
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(
        os.path.abspath(__file__)))))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    proc = subprocess.Popen(
        [sys.executable, "-m", "gridbt.hw.drivers.keeper", port, str(baudrate),
         f"{cycle_ms:g}", f"{hold_ms:g}"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0, env=env,
        start_new_session=True, close_fds=True)
    assert proc.stdout is not None
    line = b""
    end = time.monotonic() + ready_timeout_s
    while not line.endswith(b"\n") and time.monotonic() < end:
        ready, _, _ = select.select([proc.stdout], [], [], max(0.0, end - time.monotonic()))
        if not ready:
            break
        chunk = os.read(proc.stdout.fileno(), 1)
        if not chunk:
            break
        line += chunk
    text = line.decode("utf-8", "replace").strip()
    if text == "ready":
        return proc
    proc.kill()
    proc.wait()
    for stream in (proc.stdin, proc.stdout):
        if stream is not None:
            stream.close()
    if text.startswith("error: "):
        raise BaseError(f"cannot open the I/O board port {port}: {text[7:]}")
    raise BaseError(f"cannot open the I/O board port {port}: its link keeper did not start "
                    f"within {ready_timeout_s:g} s")
