"""Fuzz targets for what reaches gridbt after a mission is written (issue #29): the trace
reader (`gridbt replay`), the Nav2 GeoJSON importer (`gridbt grid import`), the Robotino 4
REST readers (one poll's four JSON bodies) and the `gridbt ctl` answer parser.

Each target takes one input (bytes) and runs it all the way through what a user would see
(the replay page's data, the grid file written and read back, the sensor frame, the
status line); only gridbt's own errors may come out. `bench/fuzz_parsers.py` runs them
(`python bench/fuzz_parsers.py trace geojson rest ctl --seconds 60`), and the slow test
run does too (tests/config/test_fuzz_parsers.py).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

Target = tuple[Callable[[bytes], None], list[bytes]]

#: Values a structure-aware mutation puts in place of one value of a seed (the issue's
#: reproducers among them: wrong kinds, 5,000 digits, NaN, deep nesting, a reused id).
_PALETTE: list[str] = [
    "null", "true", "0", "-1", "1e308", "-1e308", "1e999", "NaN", "Infinity", "7" * 5000,
    "7" * 5000 + ".5", "0.5", '""', '"A"', '"0"', '"x\\ny: [1]"', '"\\u2028"', "[]", "{}",
    "[1, 2]", '["A", "D"]', '[["A", "D"]]', '{"id": 0}', "[" * 3000 + "]" * 3000,
    '{"id": 0, "name": "r", "kind": "k", "parent": 0, "index": 0}', '"RUNNING"', "2147483648",
]


def json_mutation(rng: Any, seed: bytes) -> bytes:
    """The seed with one JSON value (anywhere in any line) replaced from `_PALETTE`, a key
    dropped, or a line duplicated or cut: inputs that stay JSON and reach the checks."""
    lines = seed.decode("utf-8", "replace").split("\n")
    k = rng.randrange(len(lines))
    op = rng.random()
    if op < 0.1:
        lines.insert(k, lines[k])
    elif op < 0.2:
        lines[k] = lines[k][: rng.randrange(len(lines[k]) + 1)]
    else:
        try:
            value = json.loads(lines[k])
        except (ValueError, RecursionError):
            value = None
        if value is not None:
            slots: list[tuple[Any, Any]] = []
            stack = [value]
            while stack and len(slots) < 5000:
                v = stack.pop()
                items = v.items() if isinstance(v, dict) else enumerate(v) \
                    if isinstance(v, list) else ()
                for key, child in items:
                    slots.append((v, key))
                    stack.append(child)
            if slots:
                parent, key = rng.choice(slots)
                if isinstance(parent, dict) and rng.random() < 0.2:
                    del parent[key]
                else:
                    parent[key] = "@@PALETTE@@"
            try:
                text = json.dumps(value, ensure_ascii=False)
            except (ValueError, RecursionError):
                text = lines[k]
            lines[k] = text.replace('"@@PALETTE@@"', rng.choice(_PALETTE))
    return "\n".join(lines).encode()


def _trace_seed() -> bytes:
    """A small real-looking trace: map, tree, a plan, a replan, a blocked edge, the end."""
    tree = [{"id": 0, "name": "Mission", "kind": "Sequence", "parent": None, "index": 0},
            {"id": 1, "name": "Plan route", "kind": "PlanRoute", "parent": 0, "index": 0},
            {"id": 2, "name": "Route", "kind": "Sequence", "parent": 0, "index": 1}]
    the_map = {"name": "m", "grid": "g", "nodes": {"A": [0.0, 0.0], "D": [0.0, 1000.0],
                                                   "E": [1000.0, 1000.0]},
               "edges": [["A", "D"], ["D", "E"]], "blocked": [],
               "obstacles": [{"shape": "box", "center_mm": [0.0, 500.0],
                              "size_mm": [200.0, 200.0], "radius_mm": None,
                              "appear_s": 0.0, "leave_s": None}],
               "start": {"node": "A", "heading_deg": 90.0},
               "goal": {"node": "E", "heading_deg": None}, "tick_hz": 20.0,
               "robot_radius_mm": 185.0, "pose": "truth"}
    sensors = {"odom": [0.0, 0.0, 90.0], "vel": [0.0, 0.0, 0.0], "bumper": False,
               "battery_v": 24.4, "min_distance_m": 0.41}
    line = {"lost": False, "offset_mm": 0.5, "heading_deg": 0.6, "crossing": False,
            "quality": 0.9, "points_px": [[71.7, 35.0], [71.5, 55.0]], "stamp": 0.0}
    recs: list[dict[str, Any]] = [
        {"t": 0.0, "tick": 1, "status": "RUNNING", "active": "Follow line A→D",
         "setpoint": [0.0, 0.0, 0.0], "node": "A", "edge": ["A", "D"], "sensors": sensors,
         "truth": [1.0, 2.0], "truth_phi_deg": 90.0, "line": line, "map": the_map,
         "tree": tree, "changes": {"0": "RUNNING", "1": "SUCCESS"},
         "events": [{"event": "planned", "t": 0.0, "route": ["A", "D", "E"], "cost": 2.0}]},
        {"t": 0.05, "tick": 2, "status": "RUNNING", "active": "Follow line A→D",
         "setpoint": [40.0, 0.0, 0.0], "node": "A", "edge": ["A", "D"], "sensors": sensors,
         "truth": [1.0, 40.0], "line": line,
         "tree_added": [{"id": 3, "name": "Follow", "kind": "FollowLine", "parent": 2,
                         "index": 0}],
         "events": [{"event": "blocked", "t": 0.05, "edge": ["D", "E"],
                     "blocked": [["D", "E"]]},
                    {"event": "replanned", "t": 0.05, "route": ["A", "D"], "blocked": "D→E"}]},
        {"t": 0.1, "tick": 3, "status": "FAILURE", "active": None, "reason": "no route",
         "setpoint": [0.0, 0.0, 0.0], "node": "D", "edge": None, "sensors": sensors,
         "tree_removed": [3], "changes": {"0": "FAILURE"}, "final_error_mm": 5.0,
         "rest": {"t": 0.2, "truth": [0.0, 1000.0], "truth_phi_deg": 90.0}},
    ]
    return "".join(json.dumps(r, ensure_ascii=False) + "\n" for r in recs).encode()


def trace_target() -> Target:
    from gridbt.errors import GridbtError
    from gridbt.telemetry.replay.page import page_data
    from gridbt.telemetry.replay.records import parse_trace
    from gridbt.telemetry.replay.run import replay_run

    def target(data: bytes) -> None:
        try:
            numbered, warnings = parse_trace(data, "fuzz.jsonl")
            run = replay_run(numbered, warnings, "fuzz.jsonl")
            json.dumps(page_data(run))
            assert run.title
            run.blocked_at(len(run.ticks) - 1)
        except GridbtError:
            pass

    seed = _trace_seed()
    return target, [seed, seed.rsplit(b"\n", 2)[0], seed.replace(b'"D", "E"', b'"E", "D"')]


def geojson_target() -> Target:
    from gridbt.errors import GridbtError
    from gridbt.world.gridfile import grid_data, grid_from_data
    from gridbt.world.nav2 import import_graph, loadable_yaml, parse_geojson

    def target(data: bytes) -> None:
        try:
            obj = parse_geojson(data.decode("utf-8", "replace"), "fuzz.geojson")
            graph, dropped = import_graph(obj, "fuzz")
            loadable_yaml(grid_data(grid_from_data(graph)), dropped, "fuzz.geojson")
        except GridbtError:
            pass

    def point(i: int, x: float, y: float, **meta: Any) -> dict[str, Any]:
        return {"type": "Feature", "geometry": {"type": "Point", "coordinates": [x, y]},
                "properties": {"id": i, "metadata": {"name": f"N{i}", **meta},
                               **({"operations": {"s": {"type": "stop", "trigger": "NODE",
                                                        "metadata": {"wait_for": 1.5}}}}
                                  if i == 1 else {})}}

    def edge(i: int, a: int, b: int, **meta: Any) -> dict[str, Any]:
        return {"type": "Feature", "geometry": {"type": "MultiLineString",
                                                "coordinates": [[[0, 0], [1, 0]]]},
                "properties": {"id": i, "startid": a, "endid": b, "cost": 0.0,
                               "metadata": meta}}

    seed = {"type": "FeatureCollection", "name": "fuzz", "features": [
        point(0, 0.0, 0.0), point(1, 1.0, 0.0), point(2, 1.0, 1.0),
        edge(3, 0, 1, speed_limit=50), edge(4, 1, 0), edge(5, 1, 2, abs_speed_limit=0.2,
                                                           penalty=2.0)]}
    return target, [json.dumps(seed).encode(), json.dumps(seed, indent=1).encode()]


def rest_target() -> Target:
    """One poll of `RestBase` with the four bodies (bumper, distances, odometry, power)
    split from the input at NUL bytes; no thread, no network."""
    from gridbt.errors import GridbtError
    from gridbt.hw.drivers import rest

    class Answer:
        def __init__(self, text: str) -> None:
            self.text, self.status_code = text, 200

    class FuzzedBase(rest.RestBase):
        bodies: dict[str, str] = {}

        def _start(self, name: str) -> None:  # no poll thread
            self._thread = None

        def _read_versions(self) -> None:
            pass

        def _request(self, method: str, path: str, body: Any = None) -> Any:
            return Answer(self.bodies.get(path, "null"))

    base = FuzzedBase("http://127.0.0.1:9")
    paths = (rest.BUMPER, rest.DISTANCES, rest.ODOMETRY, rest.POWER)

    def target(data: bytes) -> None:
        parts = data.decode("utf-8", "replace").split("\0")
        base.bodies = dict(zip(paths, parts, strict=False))
        base._battery = None
        try:
            for k in range(2):
                base._cycle(float(k))
        except GridbtError:
            pass

    seed = b"\0".join([b'{"value": false}', json.dumps([0.1] * 9).encode(),
                       b"[0.5, 0.25, 0.1, 0.2, 0.0, 0.05]",
                       b'{"voltage": 24.1, "current": 1.2, "batteryLow": false}'])
    return target, [seed, seed.replace(b"0.5", b"1e308")]


def ctl_target() -> Target:
    from gridbt.errors import GridbtError
    from gridbt.operator.channel import describe_status, parse_answer

    def target(data: bytes) -> None:
        try:
            reply = parse_answer(data, "fuzz.sock")
            if reply.get("ok"):
                describe_status(reply)
        except GridbtError:
            pass

    good = {"ok": True, "cmd": "status", "state": "running", "active": "Follow line A→D",
            "last_node": "A", "next_node": "D", "edge": ["A", "D"], "time_s": 1.5,
            "battery_v": 24.1, "replans": 0}
    return target, [json.dumps(good).encode() + b"\n", b'{"ok": false, "error": "x"}\n',
                    b'{"ok": true, "cmd": "quit"}\n']


TARGETS: dict[str, Callable[[], Target]] = {
    "trace": trace_target, "geojson": geojson_target, "rest": rest_target, "ctl": ctl_target}
