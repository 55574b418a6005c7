"""`EA09Base`: a `Base` on the Robotino I/O board's serial port (a PC wired to the board)."""

from __future__ import annotations

from gridbt.control.kinematics import DEFAULT_GEOMETRY, OmniGeometry
from gridbt.errors import BaseError
from gridbt.hw.drivers.boardbase import BoardBase
from gridbt.hw.drivers.ea09 import REPLY_LEN, FrameParser
from gridbt.hw.interfaces import Clock, Pose


class EA09Base(BoardBase):
    """A `Base` on the I/O board's serial port: one request/reply exchange per cycle.

    Behaviour (watchdog, silence, latched errors, odometry) is BoardBase's; this class is
    the serial transport.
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
        geometry: OmniGeometry = DEFAULT_GEOMETRY,
        start_pose: Pose | None = None,
        digital_outputs: int = 0,
    ) -> None:
        import serial

        super().__init__(cycle_ms=cycle_ms, clock=clock, watchdog_ms=watchdog_ms,
                         silent_ms=silent_ms, geometry=geometry, start_pose=start_pose,
                         digital_outputs=digital_outputs)
        self.port = port
        self._parser = FrameParser(REPLY_LEN)
        self._bytes_in = 0
        try:
            self._serial = serial.Serial(
                port, baudrate=baudrate, bytesize=8, parity="N", stopbits=1, timeout=0.002,
                write_timeout=0.5, xonxoff=False, rtscts=False, dsrdtr=False,
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            raise BaseError(f"cannot open the I/O board port {port}: {_reason(exc)}") from None
        self._serial_errors = (serial.SerialException, OSError)
        self._start(f"ea09 {port}")

    @property
    def link(self) -> str:
        """'I/O board on PORT'."""
        return f"I/O board on {self.port}"

    @property
    def bad_frames(self) -> int:
        """Replies dropped because their framing was wrong."""
        return self._parser.bad_frames

    def _silent_message(self) -> str:
        return (f"I/O board not responding on {self.port} for {self.silent_s * 1000:.0f} ms "
                f"(expected {REPLY_LEN}-byte REC…rec replies; got {self.frames_ok} valid, "
                f"{self._parser.bad_frames} bad frames, {self._bytes_in} bytes in all)")

    def _exchange(self, request: bytes, deadline: float) -> bytes | None:
        try:
            self._serial.write(request)
            while self.clock.now() < deadline and not self._stopping.is_set():
                data = self._serial.read(max(1, self._serial.in_waiting))
                if data:
                    self._bytes_in += len(data)
                    frames = self._parser.feed(data)
                    if frames:
                        return frames[-1]
        except self._serial_errors as exc:
            raise BaseError(f"I/O board port {self.port} failed: {exc}") from None
        return None

    def _send_final(self, request: bytes) -> None:
        try:
            self._serial.write(request)
            self._serial.flush()
        except self._serial_errors:
            pass

    def _close_link(self) -> None:
        try:
            self._serial.close()
        except self._serial_errors:
            pass


def _reason(exc: BaseException) -> str:
    """Why a port did not open, once: pyserial wraps the OSError and repeats `[Errno N]`."""
    errno = getattr(exc, "errno", None)
    if isinstance(errno, int) and errno > 0:
        import os

        return os.strerror(errno)
    return str(exc)
