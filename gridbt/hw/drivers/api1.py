"""OpenRobotinoAPI 1 over TCP: how a laptop drives the old Robotino (Robotino 1/2).

The robot's PC/104 forwards the I/O board frames over TCP (port 80 on the robot). Every
message is `[id: u8][length: u16 LE][payload]`, length at most 32000:

    id 0  IOControl       client → robot, 76 bytes
    id 1  IOStatus        robot → client, 141 bytes
    id 2  CameraControl   5 bytes
    id 3  KeepAlive       0 bytes
    id 5  ConnectionBusy  0 bytes (the robot refuses the client)
    id 6  Info            2001 bytes: 2000 bytes of NUL-padded text (`firmware: 670`),
                          then a passive-mode byte

IOControl payload: +0 image request u8, +1 shutdown u8, +2 UDP image port u16 (8080),
+4..+8 NorthStar fields, +9 the 47-byte request frame, +56 set-odometry flag u8,
+57/+61/+65 f32 odometry x, y, phi, +69 f32 ceiling calibration (1.0), +73 3 zeros.
IOStatus payload: +0 u16 board link rate (Hz), +2 the 101-byte reply frame, +103..+120
NorthStar fields, +121 passive mode u8, +122/+126/+130 f32 the robot's own odometry x, y,
phi (REC's server, IOStatus.cpp, copies them from its sensor state; OpenRobotinoAPI 1's
Odometry class reports them in mm, mm and degrees), +134 7 zeros.

Session: connect and send IOControl; the robot sends Info once, then answers every
IOControl with one IOStatus within a few ms. Without IOControl the motors stop after
~0.2 s and ~2 s after the last one the robot closes the connection. A second client is
served in passive mode (its IOControl ignored, its IOStatus a copy): gridbt refuses to
drive in passive mode, before anything moves.
"""

from __future__ import annotations

import select
import socket
import struct
from dataclasses import dataclass, field

from gridbt.control.kinematics import DEFAULT_GEOMETRY, OmniGeometry
from gridbt.errors import BaseError
from gridbt.hw.drivers.boardbase import BoardBase
from gridbt.hw.drivers.ea09 import HEAD as FRAME_HEAD
from gridbt.hw.drivers.ea09 import REPLY_LEN, REQUEST_LEN, TAIL, ProtocolError, encode_request
from gridbt.hw.interfaces import Clock, Pose

IOCONTROL, IOSTATUS, CAMERACONTROL, KEEPALIVE, CONNECTIONBUSY, INFO = 0, 1, 2, 3, 5, 6
#: Payload length of each known message id.
LENGTHS = {IOCONTROL: 76, IOSTATUS: 141, CAMERACONTROL: 5, KEEPALIVE: 0, CONNECTIONBUSY: 0,
           INFO: 2001}
NAMES = {IOCONTROL: "IOControl", IOSTATUS: "IOStatus", CAMERACONTROL: "CameraControl",
         KEEPALIVE: "KeepAlive", CONNECTIONBUSY: "ConnectionBusy", INFO: "Info"}
MAX_LENGTH = 32000
HEADER = struct.Struct("<BH")
INFO_TEXT_LEN = 2000
IOSTATUS_FRAME = 2          # offset of the reply frame in IOStatus
IOSTATUS_PASSIVE = 121      # offset of the passive-mode byte in IOStatus
IOCONTROL_FRAME = 9         # offset of the request frame in IOControl
IOSTATUS_ODOMETRY = 122     # offsets 122, 126, 130: f32 x (mm), y (mm), phi (degrees)


def encode_message(msg_id: int, payload: bytes = b"") -> bytes:
    """`[id][length u16 LE][payload]`."""
    if not 0 <= msg_id <= 255 or len(payload) > MAX_LENGTH:
        raise ValueError(f"message id {msg_id} with {len(payload)} bytes cannot be framed")
    return HEADER.pack(msg_id, len(payload)) + payload


def encode_iocontrol(request: bytes, *, shutdown: bool = False, image_request: bool = False,
                     udp_image_port: int = 8080) -> bytes:
    """The 76-byte IOControl payload carrying a 47-byte request frame (odometry not set)."""
    if len(request) != REQUEST_LEN:
        raise ValueError(f"an IOControl carries a {REQUEST_LEN}-byte request frame")
    payload = bytearray(LENGTHS[IOCONTROL])
    payload[0] = 1 if image_request else 0
    payload[1] = 1 if shutdown else 0
    struct.pack_into("<H", payload, 2, udp_image_port)
    payload[IOCONTROL_FRAME:IOCONTROL_FRAME + REQUEST_LEN] = request
    struct.pack_into("<f", payload, 69, 1.0)  # ceiling calibration
    return bytes(payload)


@dataclass(frozen=True)
class IOStatus:
    """A decoded IOStatus payload."""

    link_rate_hz: int
    frame: bytes            # the 101-byte reply frame as carried
    passive: bool
    odometry: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the robot's: mm, mm, degrees

    @property
    def frame_ok(self) -> bool:
        """True when the carried frame starts with REC and ends with rec."""
        return self.frame[:3] == FRAME_HEAD and self.frame[-3:] == TAIL


def decode_iostatus(payload: bytes) -> IOStatus:
    """The 141-byte IOStatus payload → IOStatus; ProtocolError for another length."""
    if len(payload) != LENGTHS[IOSTATUS]:
        raise ProtocolError(f"IOStatus of {len(payload)} bytes, expected {LENGTHS[IOSTATUS]}")
    return IOStatus(link_rate_hz=struct.unpack_from("<H", payload, 0)[0],
                    frame=bytes(payload[IOSTATUS_FRAME:IOSTATUS_FRAME + REPLY_LEN]),
                    passive=bool(payload[IOSTATUS_PASSIVE]),
                    odometry=struct.unpack_from("<3f", payload, IOSTATUS_ODOMETRY))


@dataclass(frozen=True)
class Info:
    """The robot's Info message: its text and whether this client is passive."""

    text: str
    passive: bool


def decode_info(payload: bytes) -> Info:
    """The 2001-byte Info payload → Info (text up to the first NUL, latin-1)."""
    if len(payload) != LENGTHS[INFO]:
        raise ProtocolError(f"Info of {len(payload)} bytes, expected {LENGTHS[INFO]}")
    text = bytes(payload[:INFO_TEXT_LEN]).split(b"\0", 1)[0].decode("latin-1")
    text = "".join(c if c.isprintable() or c in "\n\t" else "?" for c in text).strip()
    return Info(text=text, passive=bool(payload[INFO_TEXT_LEN]))


@dataclass
class MessageReader:
    """Splits a TCP byte stream into (id, payload) messages, joining split segments.

    A known id with the wrong length, or a length above 32000, means the stream is not
    (or no longer) OpenRobotinoAPI 1: ProtocolError. Unknown ids are skipped and counted.
    """

    unknown: int = 0
    _buf: bytearray = field(default_factory=bytearray)

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        """Add received bytes; return the complete messages found so far."""
        self._buf += data
        out: list[tuple[int, bytes]] = []
        while len(self._buf) >= HEADER.size:
            msg_id, length = HEADER.unpack_from(self._buf, 0)
            if length > MAX_LENGTH:
                raise ProtocolError(f"message id {msg_id} announces {length} bytes "
                                    f"(at most {MAX_LENGTH})")
            if msg_id in LENGTHS and length != LENGTHS[msg_id]:
                raise ProtocolError(f"{NAMES[msg_id]} message of {length} bytes, expected "
                                    f"{LENGTHS[msg_id]}")
            if len(self._buf) < HEADER.size + length:
                break
            payload = bytes(self._buf[HEADER.size:HEADER.size + length])
            del self._buf[:HEADER.size + length]
            if msg_id in LENGTHS:
                out.append((msg_id, payload))
            else:
                self.unknown += 1
        return out

    @property
    def pending(self) -> int:
        """Bytes held back waiting for the rest of a message."""
        return len(self._buf)


class Api1Base(BoardBase):
    """A `Base` on the old Robotino over OpenRobotinoAPI 1: IOControl out every cycle, the
    IOStatus reply decoded into the newest SensorFrame by the background thread.

    Opening fails with a BaseError naming the cause when the robot is unreachable, answers
    ConnectionBusy, or serves this client in passive mode (another client is in control).
    """

    def __init__(
        self,
        host: str,
        port: int,
        cycle_ms: float = 30.0,
        clock: Clock | None = None,
        *,
        watchdog_ms: float = 250.0,
        silent_ms: float = 500.0,
        connect_timeout_ms: float = 2000.0,
        geometry: OmniGeometry = DEFAULT_GEOMETRY,
        start_pose: Pose | None = None,
        digital_outputs: int = 0,
    ) -> None:
        super().__init__(cycle_ms=cycle_ms, clock=clock, watchdog_ms=watchdog_ms,
                         silent_ms=silent_ms, geometry=geometry, start_pose=start_pose,
                         digital_outputs=digital_outputs)
        self.host, self.port = host, int(port)
        self.info: Info | None = None
        self.link_rate_hz: int | None = None
        self.last_status_payload: bytes | None = None
        #: the robot's own odometry from the newest IOStatus (x mm, y mm, phi degrees)
        self.robot_odometry: tuple[float, float, float] | None = None
        self._reader = MessageReader()
        self._bad = 0
        self._timeout_s = connect_timeout_ms / 1000.0
        try:
            self._sock = socket.create_connection((host, self.port), timeout=self._timeout_s)
        except OSError as exc:
            raise BaseError(f"cannot connect to the robot at {self.link_addr}: "
                            f"{exc.strerror or exc}") from None
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        try:
            self._handshake()
        except BaseException:
            self._close_link()
            raise
        self._sock.settimeout(self.silent_s)  # a send that cannot finish by then: link lost
        self._start(f"api1 {self.link_addr}")

    @property
    def link_addr(self) -> str:
        """'host:port'."""
        return f"{self.host}:{self.port}"

    @property
    def link(self) -> str:
        """'robot at host:port'."""
        return f"robot at {self.link_addr}"

    @property
    def bad_frames(self) -> int:
        """IOStatus messages whose reply frame was malformed."""
        return self._bad

    def _silent_message(self) -> str:
        return (f"robot at {self.link_addr} silent: no IOStatus for "
                f"{self.silent_s * 1000:.0f} ms (got {self.frames_ok} valid)")

    # -- opening --
    def _handshake(self) -> None:
        """Zero IOControl out; wait for Info and the first IOStatus; refuse passive mode."""
        self._sock.sendall(encode_message(IOCONTROL, encode_iocontrol(
            encode_request((0.0, 0.0, 0.0), self.digital_outputs))))
        deadline = self.clock.now() + self._timeout_s
        status: IOStatus | None = None
        while status is None or self.info is None:
            remaining = deadline - self.clock.now()
            if remaining <= 0:
                got = "Info" if self.info else ("IOStatus" if status else "nothing")
                raise BaseError(f"robot at {self.link_addr} did not answer as "
                                f"OpenRobotinoAPI 1 within {self._timeout_s:g} s (got {got})")
            self._sock.settimeout(remaining)
            try:
                data = self._sock.recv(65536)
            except TimeoutError:
                continue
            except OSError as exc:
                raise BaseError(f"robot at {self.link_addr}: {exc.strerror or exc}") from None
            if not data:
                raise BaseError(f"robot at {self.link_addr} closed the connection before "
                                "answering")
            for msg_id, payload in self._feed(data):
                if msg_id == CONNECTIONBUSY:
                    raise BaseError(f"robot at {self.link_addr} answered ConnectionBusy: "
                                    "another client is connected; close it and try again")
                if msg_id == INFO:
                    self.info = decode_info(payload)
                elif msg_id == IOSTATUS:
                    status = decode_iostatus(payload)
        if self.info.passive or status.passive:
            raise BaseError(f"robot at {self.link_addr} serves this client in passive mode: "
                            "another client is in control; close it and try again")

    def _feed(self, data: bytes) -> list[tuple[int, bytes]]:
        try:
            return self._reader.feed(data)
        except ProtocolError as exc:
            raise ProtocolError(f"robot at {self.link_addr} sent a malformed message: "
                                f"{exc}") from None

    # -- transport hooks --
    def _exchange(self, request: bytes, deadline: float) -> bytes | None:
        try:
            self._sock.sendall(encode_message(IOCONTROL, encode_iocontrol(request)))
        except TimeoutError:
            raise BaseError(f"robot at {self.link_addr} stopped reading (IOControl not sent "
                            f"within {self.silent_s * 1000:.0f} ms)") from None
        except OSError as exc:
            raise BaseError(f"robot at {self.link_addr}: connection lost "
                            f"({exc.strerror or exc})") from None
        while not self._stopping.is_set():
            remaining = deadline - self.clock.now()
            if remaining <= 0:
                return None
            try:
                ready, _, _ = select.select([self._sock], [], [], remaining)
                if not ready:
                    return None
                data = self._sock.recv(65536)
            except (BlockingIOError, TimeoutError):
                continue
            except OSError as exc:
                raise BaseError(f"robot at {self.link_addr}: connection lost "
                                f"({exc.strerror or exc})") from None
            if not data:
                raise BaseError(f"robot at {self.link_addr} closed the connection")
            frame = None
            for msg_id, payload in self._feed(data):
                if msg_id == CONNECTIONBUSY:
                    raise BaseError(f"robot at {self.link_addr} answered ConnectionBusy")
                if msg_id == INFO:
                    self.info = decode_info(payload)
                if msg_id != IOSTATUS:
                    continue
                status = decode_iostatus(payload)
                if status.passive:
                    raise BaseError(f"robot at {self.link_addr} switched this client to "
                                    "passive mode: another client took control")
                if not status.frame_ok:
                    self._bad += 1
                    continue
                self.link_rate_hz = status.link_rate_hz
                self.last_status_payload = payload
                self.robot_odometry = status.odometry
                frame = status.frame
            if frame is not None:
                return frame
        return None

    def _accept(self, frame: bytes) -> None:
        """The board reply as any board link's, plus the robot's own odometry beside it."""
        super()._accept(frame)
        with self._lock:
            if self._frame is not None:
                self._frame.extra["robot_odometry"] = self.robot_odometry

    def _send_final(self, request: bytes) -> None:
        try:
            self._sock.settimeout(0.5)
            self._sock.sendall(encode_message(IOCONTROL, encode_iocontrol(request)))
        except OSError:
            pass

    def _close_link(self) -> None:
        try:
            self._sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        try:
            self._sock.close()
        except OSError:
            pass
