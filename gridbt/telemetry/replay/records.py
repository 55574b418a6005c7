"""A trace file read as untrusted input: every record parsed in bounded time and memory and
every field a viewer uses checked for its type, before anything is drawn.

A trace comes from anywhere (a robot's disk, a mail, a fuzzer), so `read_trace`:

- reads it through the one file gate (`gridbt.config.yamlfile.read_bytes`: a regular
  file of at most `MAX_TRACE_BYTES`; a FIFO or /dev/zero is refused, not read forever);
- parses each line with numbers held to `MAX_NUMBER_CHARS` characters (no 5,000-digit
  whole numbers to convert), no NaN or Infinity, nesting at most `MAX_DEPTH` deep;
- checks each known key's type (`check_record`, `check_map`): a list where `sensors`
  goes, a string in `odom`, a number for `events` are refused; keys it does not know are
  kept as they are (a newer gridbt's records replay on an older one);
- takes a last line cut short (the disk filled up while the run wrote it) as the end of
  the trace, with a warning; a broken line anywhere else is an error.

Every refusal is one `InputError` `FILE:LINE: key: what was expected, what came` (exit 2).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gridbt.config.yamlfile import read_bytes
from gridbt.errors import InputError
from gridbt.telemetry.trace import STATUSES

#: Largest trace read, bytes (an hour at 20 Hz is about 100 MB).
MAX_TRACE_BYTES = 512 << 20
#: Longest number in a record, characters (a float's repr is at most 24).
MAX_NUMBER_CHARS = 40
#: Deepest nesting of lists and objects in a record (gridbt writes 5).
MAX_DEPTH = 24
#: Most tree nodes a trace may describe (gridbt's trees have dozens).
MAX_TREE_NODES = 20_000


class Bad(Exception):
    """A value of the wrong kind at `key` (the message says what was expected)."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"{key}: {message}" if key else message)


def kind(value: Any) -> str:
    """What a JSON value is, for a message: `a string`, `a list`, `null`, ..."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    return {int: "a number", float: "a number", str: "a string", list: "a list",
            dict: "an object"}.get(type(value), type(value).__name__)


# ----- parsing one line ---------------------------------------------------------------------
def _number(text: str, make: Callable[[str], Any]) -> Any:
    if len(text) > MAX_NUMBER_CHARS:
        raise ValueError(f"a number of {len(text)} characters (at most {MAX_NUMBER_CHARS})")
    value = make(text)
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"the number {text[:20]} is out of range")
    return value


def _constant(text: str) -> Any:
    raise ValueError(f"{text} is not a number a trace holds")


def parse_line(line: str) -> Any:
    """One JSON record under this module's bounds; ValueError saying what is wrong."""
    try:
        value = json.loads(line, parse_int=lambda s: _number(s, int),
                           parse_float=lambda s: _number(s, float), parse_constant=_constant)
    except RecursionError:
        raise ValueError(f"nested deeper than {MAX_DEPTH} levels") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"not a JSON record ({exc.msg})") from None
    _check_depth(value)
    return value


def _check_depth(value: Any) -> None:
    stack = [(value, 0)]
    while stack:
        v, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise ValueError(f"nested deeper than {MAX_DEPTH} levels")
        if isinstance(v, dict):
            stack.extend((x, depth + 1) for x in v.values())
        elif isinstance(v, list):
            stack.extend((x, depth + 1) for x in v)


# ----- the types of a record's keys -----------------------------------------------------------
Check = Callable[[Any, str], None]


def number(value: Any, key: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise Bad(key, f"expected a number, got {kind(value)}")


def whole(value: Any, key: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise Bad(key, f"expected a whole number, got {kind(value)}")


def text(value: Any, key: str) -> None:
    if not isinstance(value, str):
        raise Bad(key, f"expected a string, got {kind(value)}")


def flag(value: Any, key: str) -> None:
    if not isinstance(value, bool):
        raise Bad(key, f"expected true or false, got {kind(value)}")


def optional(check: Check) -> Check:
    def run(value: Any, key: str) -> None:
        if value is not None:
            check(value, key)
    return run


def list_of(check: Check, length: int | None = None) -> Check:
    def run(value: Any, key: str) -> None:
        if not isinstance(value, list):
            raise Bad(key, f"expected a list, got {kind(value)}")
        if length is not None and len(value) != length:
            raise Bad(key, f"expected a list of {length}, got {len(value)} items")
        for i, item in enumerate(value):
            check(item, f"{key}[{i}]")
    return run


def obj(fields: dict[str, Check], required: tuple[str, ...] = ()) -> Check:
    """An object whose known keys have these types (other keys are left alone)."""
    def run(value: Any, key: str) -> None:
        if not isinstance(value, dict):
            raise Bad(key, f"expected an object, got {kind(value)}")
        for name in required:
            if name not in value:
                raise Bad(key, f"has no {name!r}")
        for name, check in fields.items():
            if name in value:
                check(value[name], f"{key}.{name}" if key else name)
    return run


def one_of(*allowed: str) -> Check:
    def run(value: Any, key: str) -> None:
        if value not in allowed:
            shown = repr(value)[:40] if isinstance(value, str) else kind(value)
            raise Bad(key, f"expected one of {', '.join(allowed)}, got {shown}")
    return run


def mapping(check: Check) -> Check:
    def run(value: Any, key: str) -> None:
        if not isinstance(value, dict):
            raise Bad(key, f"expected an object, got {kind(value)}")
        for name, item in value.items():
            check(item, f"{key}.{name[:40]}")
    return run


def node_id(value: Any, key: str) -> None:
    """A tree node's id in `changes`: the key is a whole number written as a string."""
    if not (isinstance(value, str) and value.isdecimal() and len(value) <= 9):
        raise Bad(key, f"expected a node id, got {value[:20]!r}")


POINT = list_of(number, 2)
POSE = list_of(number, 3)
EDGE = list_of(text, 2)
TREE_NODE = obj({"id": whole, "name": text, "kind": text, "parent": optional(whole),
                 "index": whole}, required=("id", "name"))
_EVENT = obj({"event": text, "t": number}, required=("event",))
_ROUTE = obj({"route": list_of(text)})
_BLOCKED = obj({"blocked": list_of(EDGE)})


def EVENT(value: Any, key: str) -> None:  # noqa: N802 - a check, like the constants
    """An event: its kind and time; what a viewer draws from it (a planned route, the
    edges blocked) typed for the kinds that carry them."""
    _EVENT(value, key)
    if value["event"] in ("planned", "replanned"):
        _ROUTE(value, key)
    elif value["event"] == "blocked":
        _BLOCKED(value, key)
_changes = mapping(one_of(*STATUSES))

RECORD = obj({
    "t": number, "tick": whole, "status": text, "active": optional(text),
    "reason": optional(text), "setpoint": optional(POSE), "node": optional(text),
    "edge": optional(EDGE), "progress": optional(obj({})),
    "sensors": optional(obj({"odom": optional(POSE), "vel": optional(POSE),
                             "bumper": optional(flag), "battery_v": optional(number),
                             "min_distance_m": optional(number)})),
    "truth": optional(POINT), "truth_phi_deg": optional(number),
    "line": optional(obj({"lost": flag, "offset_mm": optional(number),
                          "heading_deg": optional(number), "crossing": flag,
                          "quality": optional(number), "points_px": list_of(POINT),
                          "stamp": optional(number)})),
    "events": list_of(EVENT), "tree": list_of(TREE_NODE), "tree_added": list_of(TREE_NODE),
    "tree_removed": list_of(whole), "changes": _changes,
    "final_error_mm": optional(number), "final_heading_error_deg": optional(number),
    "rest": optional(obj({"t": number, "truth": POINT, "truth_phi_deg": number})),
    "control": optional(text), "map": obj({}),
}, required=("t", "tick"))

OBSTACLE = obj({"shape": one_of("box", "cylinder"), "center_mm": POINT,
                "size_mm": optional(POINT), "radius_mm": optional(number),
                "appear_s": optional(number), "leave_s": optional(number)},
               required=("shape", "center_mm"))
MAP = obj({"name": text, "grid": text, "nodes": mapping(POINT), "edges": list_of(EDGE),
           "blocked": list_of(EDGE), "obstacles": list_of(OBSTACLE),
           "start": obj({"node": text, "heading_deg": number}, required=("node",)),
           "goal": obj({"node": text, "heading_deg": optional(number)}, required=("node",)),
           "tick_hz": number, "robot_radius_mm": number, "pose": one_of("truth", "odometry")},
          required=("nodes",))


def check_record(rec: Any) -> None:
    """A record's known keys have their types (Bad otherwise)."""
    if not isinstance(rec, dict) or "t" not in rec or "tick" not in rec:
        raise Bad("", "not a gridbt trace record (no 't' and 'tick')")
    RECORD(rec, "")


def check_map(mapping_: Any, key: str = "map") -> None:
    """The map a replay draws: typed, and every edge, start and goal on its nodes."""
    MAP(mapping_, key)
    nodes = mapping_["nodes"]
    for i, ob in enumerate(mapping_.get("obstacles") or []):
        if ob["shape"] == "box" and ob.get("size_mm") is None:
            raise Bad(f"{key}.obstacles[{i}]", "a box without size_mm")
        if ob["shape"] == "cylinder" and ob.get("radius_mm") is None:
            raise Bad(f"{key}.obstacles[{i}]", "a cylinder without radius_mm")
    for name in ("edges", "blocked"):
        for i, (a, b) in enumerate(mapping_.get(name) or []):
            if a not in nodes or b not in nodes:
                raise Bad(f"{key}.{name}[{i}]", f"{a[:20]!r}-{b[:20]!r} is not between two "
                          "nodes of the map")
    for name in ("start", "goal"):
        end = mapping_.get(name)
        if end is not None and end["node"] not in nodes:
            raise Bad(f"{key}.{name}.node", f"{end['node'][:20]!r} is not a node of the map")


def check_on_map(rec: dict[str, Any], nodes: dict[str, Any]) -> None:
    """The routes and blocked edges of a record's events name nodes of the map."""
    for i, ev in enumerate(rec.get("events") or []):
        if ev["event"] not in ("planned", "replanned", "blocked"):
            continue
        for n in ev.get("route") or []:
            if n not in nodes:
                raise Bad(f"events[{i}].route", f"{n[:20]!r} is not a node of the map")
        for a, b in (ev.get("blocked") or []) if ev["event"] == "blocked" else []:
            if a not in nodes or b not in nodes:
                raise Bad(f"events[{i}].blocked", f"{a[:20]!r}-{b[:20]!r} is not between "
                          "two nodes of the map")


# ----- the whole file -------------------------------------------------------------------------
def read_trace(path: str | Path) -> tuple[list[tuple[int, dict[str, Any]]], list[str]]:
    """The trace's records with their line numbers, and warnings (a torn last record).
    Every malformed input is one InputError naming the file and line."""
    return parse_trace(read_bytes(path, "a trace (.jsonl)", MAX_TRACE_BYTES), str(path))


def parse_trace(raw: bytes, path: str) -> tuple[list[tuple[int, dict[str, Any]]], list[str]]:
    """`read_trace` on bytes already read (`path` names them in messages)."""
    torn_tail = bool(raw) and not raw.endswith(b"\n")
    lines = raw.split(b"\n")
    last = max((n for n, line in enumerate(lines, 1) if line.strip()), default=0)
    records: list[tuple[int, dict[str, Any]]] = []
    warnings: list[str] = []
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            rec = parse_line(line.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            why = "not UTF-8 text" if isinstance(exc, UnicodeDecodeError) else str(exc)
            if n == last and torn_tail and records:
                warnings.append(f"{path}:{n}: the last record is cut short (the disk was "
                                f"full?); replaying the {len(records)} whole records before it")
                break
            raise InputError(f"{path}:{n}: {why}") from None
        try:
            check_record(rec)
        except Bad as exc:
            raise InputError(f"{path}:{n}: {exc}") from None
        records.append((n, rec))
    if not records:
        raise InputError(f"{path}: empty trace")
    return records, warnings


__all__ = ["MAX_DEPTH", "MAX_NUMBER_CHARS", "MAX_TRACE_BYTES", "MAX_TREE_NODES", "Bad",
           "check_map", "check_on_map", "check_record", "parse_line", "parse_trace",
           "read_trace"]
