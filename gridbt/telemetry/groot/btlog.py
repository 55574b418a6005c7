"""Groot2's log files (`.btlog`, BT.CPP's `FileLogger2`), written and read.

The layout, from `src/loggers/bt_file_logger_v2.cpp` (all integers little-endian):

    offset  size  what
    0       18    "BTCPP4-FileLogger2" (ASCII, no terminator)
    18      1     protocol: 1
    19      4     N, the XML's length (int32)
    23      N     the tree as XML with `_uid`s (what `WriteTreeToXML(tree, true, true)` writes)
    23+N    8     the first timestamp: microseconds since the Unix epoch (int64)
    31+N    9*k   k transitions, each: 6 bytes microseconds since the first timestamp
                  (the low 6 bytes of a uint64), 2 bytes the node's uid (uint16), 1 byte
                  its new status (0 IDLE, 1 RUNNING, 2 SUCCESS, 3 FAILURE, 4 SKIPPED)

BT.CPP's logger reports transitions to IDLE too (`enableTransitionToIdle(true)`).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import IO

MAGIC = b"BTCPP4-FileLogger2"
PROTOCOL = 1
_TRANSITION = 9


@dataclass(frozen=True)
class Transition:
    """One status change: microseconds since the log's first timestamp, uid, status."""

    usec: int
    uid: int
    status: int


def header(xml: str, first_usec: int) -> bytes:
    """The bytes before the first transition (module doc: offsets 0 to 31+N)."""
    body = xml.encode("utf-8")
    return (MAGIC + bytes([PROTOCOL]) + struct.pack("<i", len(body)) + body
            + struct.pack("<q", first_usec))


def transition(usec: int, uid: int, status: int) -> bytes:
    """One 9-byte transition record."""
    return (max(0, usec) & 0xFFFF_FFFF_FFFF).to_bytes(6, "little") + struct.pack("<HB", uid,
                                                                                 status)


@dataclass
class Btlog:
    """A decoded log: the XML, the first timestamp (µs since the epoch), the transitions."""

    xml: str
    first_usec: int
    transitions: list[Transition]


def parse(data: bytes) -> Btlog:
    """Decode a .btlog (module doc); ValueError when it is not one."""
    if data[:18] != MAGIC:
        raise ValueError("not a Groot2 log (no BTCPP4-FileLogger2 magic)")
    if len(data) < 23 or data[18] != PROTOCOL:
        raise ValueError(f"unknown FileLogger2 protocol {data[18] if len(data) > 18 else '-'}")
    (n,) = struct.unpack_from("<i", data, 19)
    if n < 0 or len(data) < 31 + n:
        raise ValueError("truncated Groot2 log header")
    xml = data[23:23 + n].decode("utf-8")
    (first,) = struct.unpack_from("<q", data, 23 + n)
    body = data[31 + n:]
    if len(body) % _TRANSITION:
        raise ValueError(f"truncated transition at byte {31 + n + len(body) // 9 * 9}")
    out = [Transition(int.from_bytes(body[i:i + 6], "little"),
                      *struct.unpack_from("<HB", body, i + 6))
           for i in range(0, len(body), _TRANSITION)]
    return Btlog(xml, first, out)


def read(path: str) -> Btlog:
    with open(path, "rb") as fh:
        return parse(fh.read())


class BtlogFile:
    """One .btlog being written: the header once, then transitions as they come."""

    def __init__(self, path: str, xml: str, first_usec: int) -> None:
        self.path = path
        self.first_usec = first_usec
        self.count = 0
        self._fh: IO[bytes] = open(path, "wb")  # noqa: SIM115 - closed in close()
        self._fh.write(header(xml, first_usec))

    def write(self, usec: int, items: list[tuple[int, int]]) -> None:
        """Transitions (uid, status) that happened `usec` after the first timestamp."""
        if items:
            self._fh.write(b"".join(transition(usec, uid, st) for uid, st in items))
            self.count += len(items)

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()
