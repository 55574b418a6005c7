"""Reading Foxglove messages by hand, for the tests: protobuf wire format, WebSocket frames.

Written from the published descriptions, not from gridbt's writer:
- protobuf wire format: each field is a varint key ``(number << 3) | wire_type``; wire
  type 0 = varint, 1 = 8 bytes little-endian (double), 2 = varint length + bytes
  (strings, bytes, nested messages, packed repeated), 5 = 4 bytes little-endian.
  proto3 leaves out fields at their default (0, "", false).
- foxglove message fields (foxglove/schemas ``*.proto``): Timestamp {seconds 1, nanos 2};
  PoseInFrame {timestamp 1, frame_id 2, pose 3}; Pose {position 1, orientation 2};
  Vector3 {x 1, y 2, z 3}; Quaternion {x 1, y 2, z 3, w 4}; Log {timestamp 1, level 2,
  message 3, name 4, file 5, line 6}; SceneUpdate {deletions 1, entities 2};
  SceneEntity {timestamp 1, frame_id 2, id 3}; CompressedImage {timestamp 1, data 2,
  format 3, frame_id 4}; ImageAnnotations {circles 1, points 2, texts 3};
  PointsAnnotation {timestamp 1, type 2, points 3}; Point2 {x 1, y 2}.
- Foxglove WebSocket protocol, server → client binary "Message Data": byte 0 opcode 0x01,
  bytes 1-4 subscription id (uint32 LE), bytes 5-12 log time in ns (uint64 LE), then the
  message payload in the channel's encoding.
"""

from __future__ import annotations

import math
import struct
from collections import defaultdict
from typing import Any


def varint(buf: bytes, i: int) -> tuple[int, int]:
    out = shift = 0
    while True:
        b = buf[i]
        i += 1
        out |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return out, i


def fields(buf: bytes) -> dict[int, list[Any]]:
    """field number -> values: int (varint), bytes (length-delimited, 8- and 4-byte)."""
    out: dict[int, list[Any]] = defaultdict(list)
    i = 0
    while i < len(buf):
        key, i = varint(buf, i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, i = varint(buf, i)
        elif wire == 1:
            value, i = buf[i:i + 8], i + 8
        elif wire == 2:
            n, i = varint(buf, i)
            value, i = buf[i:i + n], i + n
        elif wire == 5:
            value, i = buf[i:i + 4], i + 4
        else:
            raise ValueError(f"wire type {wire} at byte {i}")
        out[number].append(value)
    return out


def double(f: dict[int, list[Any]], number: int) -> float:
    """A double field (0.0 when proto3 left it out)."""
    return struct.unpack("<d", f[number][0])[0] if f.get(number) else 0.0


def text(f: dict[int, list[Any]], number: int) -> str:
    return f[number][0].decode() if f.get(number) else ""


def stamp_s(raw: bytes) -> float:
    f = fields(raw)
    return (f[1][0] if f.get(1) else 0) + (f[2][0] if f.get(2) else 0) / 1e9


def pose_in_frame(buf: bytes) -> dict[str, Any]:
    """PoseInFrame -> {t, frame_id, x, y, z (m), yaw_deg}."""
    f = fields(buf)
    pose = fields(f[3][0]) if f.get(3) else {}
    pos = fields(pose[1][0]) if pose.get(1) else {}
    q = fields(pose[2][0]) if pose.get(2) else {}
    qz, qw = double(q, 3), double(q, 4)
    return {"t": stamp_s(f[1][0]) if f.get(1) else 0.0, "frame_id": text(f, 2),
            "x": double(pos, 1), "y": double(pos, 2), "z": double(pos, 3),
            "yaw_deg": math.degrees(2.0 * math.atan2(qz, qw))}


def log(buf: bytes) -> dict[str, Any]:
    f = fields(buf)
    return {"t": stamp_s(f[1][0]) if f.get(1) else 0.0, "level": f[2][0] if f.get(2) else 0,
            "message": text(f, 3), "name": text(f, 4)}


def ws_message_data(frame: bytes) -> tuple[int, int, bytes]:
    """A binary WebSocket frame -> (subscription id, log time ns, payload)."""
    assert frame[0] == 0x01, f"opcode {frame[0]:#x} is not Message Data"
    sub, log_time = struct.unpack_from("<IQ", frame, 1)
    return sub, log_time, frame[13:]


def descriptor_fields(file_descriptor_set: bytes, message: str) -> dict[str, int]:
    """Field name -> number of `message` (e.g. "PoseInFrame") in a FileDescriptorSet.

    google/protobuf/descriptor.proto: FileDescriptorSet {file 1}; FileDescriptorProto
    {name 1, package 2, message_type 4}; DescriptorProto {name 1, field 2};
    FieldDescriptorProto {name 1, number 3}.
    """
    for raw_file in fields(file_descriptor_set).get(1, []):
        for raw_msg in fields(raw_file).get(4, []):
            m = fields(raw_msg)
            if text(m, 1) == message:
                return {text(fd, 1): fd[3][0] for fd in map(fields, m.get(2, []))}
    raise KeyError(message)
