"""The link keeper: a small child process that holds the I/O board's serial port.

Why: the EA09 firmware has no stop on serial silence (its 200 ms stop is commented out in
every published branch; the EA05 has none), so a board on a direct serial link keeps its
last set-point when the PC stops sending. If `gridbt run` is killed (SIGKILL included) or
stopped (SIGSTOP) mid-edge, nothing in that process can send the zero. The keeper is a
process of its own that can: REC's own PC daemon (`controld2`) keeps a 500 ms motor
timeout the same way.

Protocol on its pipes: the parent writes 47-byte request frames to the keeper's stdin; the
keeper writes each to the port at once and passes every byte the board sends back on
stdout as it came (the parent frames the replies and counts what is bad). Between
requests it repeats the newest one every cycle (once the parent is half a cycle late), so
the board always has a fresh frame.
It sends a zero request (the newest request with the three motors braked and at speed 0;
outputs kept) and exits when:

- no request came for `hold_ms` (the parent hangs, or is stopped by SIGSTOP),
- its stdin closes (the parent closed the link, or died: SIGKILL closes the pipe),
- its parent changes (the parent died and the keeper was re-parented),
- it gets SIGTERM or SIGHUP.

It starts in a session of its own (the terminal's Ctrl-C / Ctrl-Z reach the parent only,
which then closes the link in order). Its first line on stdout is `ready` or
`error: REASON`. Started as `python -m gridbt.hw.drivers.keeper PORT BAUD CYCLE_MS HOLD_MS`
by `ea09_serial.EA09Base`.
"""

from __future__ import annotations

import os
import select
import signal
import sys
import time

from gridbt.hw.drivers.ea09 import REQUEST_LEN, FrameParser, encode_request

ZERO_REQUEST = encode_request((0.0, 0.0, 0.0))


def zeroed(request: bytes) -> bytes:
    """The request with motors 0-2 braked (block +0 bit 0 clear), speed 0 (+2) and
    direction positive (+1 bit 1); the outputs and everything else kept. Blocks of 10
    bytes start at 4, 14, 24."""
    buf = bytearray(request)
    for o in (4, 14, 24):
        buf[o] &= 0xFE
        buf[o + 1] = (buf[o + 1] & ~0x02 & 0xFF) | 0x02
        buf[o + 2] = 0
    return bytes(buf)


class Keeper:
    """The keeper's loop on an open port (any object with `fileno`, `write`, `read`,
    `in_waiting`, `flush`, `close`: a pyserial Serial); `source`/`sink` are the pipe fds."""

    def __init__(self, port: object, cycle_s: float, hold_s: float,
                 source: int = 0, sink: int = 1) -> None:
        self.port = port
        self.cycle_s = cycle_s
        self.hold_s = hold_s
        self.source, self.sink = source, sink
        self.parent = os.getppid()
        self._requests = FrameParser(REQUEST_LEN)
        self._last = ZERO_REQUEST
        self._moving = False
        self._stop = False

    def terminate(self, *_: object) -> None:
        """Signal handler: end the loop (the zero goes out on the way out)."""
        self._stop = True

    def _write(self, frame: bytes) -> None:
        self.port.write(frame)  # type: ignore[attr-defined]

    def run(self) -> str:
        """Serve until a reason to stop; send the zero; return the reason."""
        last_t = time.monotonic()
        next_send = last_t + self.cycle_s
        port_fd = self.port.fileno()  # type: ignore[attr-defined]
        reason = "signal"
        while not self._stop:
            now = time.monotonic()
            try:
                ready, _, _ = select.select([self.source, port_fd], [], [],
                                            max(0.0, min(next_send - now, 0.05)))
            except InterruptedError:
                continue
            now = time.monotonic()
            if self.source in ready:
                data = os.read(self.source, 4096)
                if not data:
                    reason = "parent closed the link"
                    break
                for frame in self._requests.feed(data):
                    self._last, last_t = frame, now
                    self._write(frame)
                    # repeat only when the parent's next request is late (half a cycle
                    # of slack), so a punctual parent alone sets the pace on the wire
                    next_send = now + 1.5 * self.cycle_s
            if port_fd in ready:
                data = self.port.read(max(1, self.port.in_waiting))  # type: ignore[attr-defined]
                try:   # the sink is non-blocking: a parent that stopped reading loses bytes
                    os.write(self.sink, data)
                except BlockingIOError:
                    pass
            if os.getppid() != self.parent:
                reason = "parent gone"
                break
            if now - last_t > self.hold_s:
                reason = f"no set-point for {self.hold_s * 1000:.0f} ms"
                break
            if now >= next_send:
                self._write(self._last)
                next_send = max(next_send + self.cycle_s, now)
        self._write(zeroed(self._last))
        self.port.flush()  # type: ignore[attr-defined]
        return reason


def main(argv: list[str]) -> int:
    """`keeper PORT BAUD CYCLE_MS HOLD_MS`: open the port, say `ready`, keep the link."""
    import serial

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    port_name, baud, cycle_ms, hold_ms = argv[0], int(argv[1]), float(argv[2]), float(argv[3])
    try:
        port = serial.Serial(port_name, baudrate=baud, bytesize=8, parity="N", stopbits=1,
                             timeout=0, write_timeout=0.5, xonxoff=False, rtscts=False,
                             dsrdtr=False)
    except (serial.SerialException, OSError, ValueError) as exc:
        errno = getattr(exc, "errno", None)
        why = os.strerror(errno) if isinstance(errno, int) and errno > 0 else str(exc)
        os.write(1, f"error: {why}\n".encode())
        return 3
    keeper = Keeper(port, cycle_ms / 1000.0, hold_ms / 1000.0)
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, keeper.terminate)
    os.write(1, b"ready\n")
    os.set_blocking(1, False)
    try:
        reason = keeper.run()
    except (serial.SerialException, OSError) as exc:
        os.write(2, f"keeper: {port_name} failed: {exc}\n".encode())
        try:
            port.write(zeroed(keeper._last))
        except (serial.SerialException, OSError):
            pass
        return 4
    finally:
        try:
            port.close()
        except (serial.SerialException, OSError):
            pass
    if reason != "parent closed the link":   # an orderly close says nothing
        os.write(2, f"gridbt: link keeper: zero sent on {port_name}: {reason}\n".encode())
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
