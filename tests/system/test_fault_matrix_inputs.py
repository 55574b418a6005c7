"""The fault matrix's bad-input rows (issue #29 items 5-7): what arrives after a mission is
written (a trace to replay, an image or calibration to read, a route graph to import) is
untrusted input. Each row gives one `gridbt: error: FILE...` line and exit 2, in under
2 s of CPU, with no traceback; a trace torn by a full disk replays with a warning.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from gridbt.cli import main as cli
from tests.conftest import mission_path

CPU_S = 2.0
Mutate = Callable[[list[dict[str, Any]]], Any]  # records -> text of the bad trace (or None)


@contextlib.contextmanager
def at_most(seconds: float) -> Iterator[None]:
    """Fail (instead of hanging the suite) if the block takes longer than `seconds`."""

    def expire(signum: int, frame: Any) -> None:
        raise TimeoutError(f"still running after {seconds} s (hangs or reads forever)")

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, float]:
    """exit code, stderr and CPU seconds of one `gridbt` command (a hang fails in 10 s)."""
    cpu = time.process_time()
    with at_most(10.0):
        code = cli.main(argv)
    cpu = time.process_time() - cpu
    return code, capsys.readouterr().err, cpu


def one_error(code: int, err: str, cpu: float, *expect: str) -> None:
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("gridbt: error: "), err
    for text in expect:
        assert text in lines[0], lines[0]
    assert "Traceback" not in err and "internal error" not in err
    assert cpu < CPU_S, f"{cpu:.2f} s of CPU"


# ----- item 5: a trace is untrusted input ----------------------------------------------------
def jsonl(records: list[dict[str, Any]]) -> str:
    return "".join(json.dumps(r) + "\n" for r in records)


def set_key(i: int, key: str, value: Any, raw: str | None = None) -> Mutate:
    """Record i's `key` (a dotted path) set to `value` (or to the raw JSON text `raw`)."""

    def mutate(records: list[dict[str, Any]]) -> str:
        rec = records[i]
        *parents, last = key.split(".")
        for p in parents:
            rec = rec[p]
        rec[last] = "@@RAW@@" if raw is not None else value
        text = jsonl(records)
        return text.replace('"@@RAW@@"', raw) if raw is not None else text

    return mutate


def first_route(records: list[dict[str, Any]]) -> dict[str, Any]:
    return next(e for e in records[0]["events"] if e["event"] == "planned")


def route_is(value: Any) -> Mutate:
    def mutate(records: list[dict[str, Any]]) -> str:
        first_route(records)["route"] = value
        return jsonl(records)
    return mutate


def root_id_reused(records: list[dict[str, Any]]) -> str:
    """A node that reuses the root's id, as its child (today's reader walked forever)."""
    records[0]["tree"].append({"id": 0, "name": "loop", "kind": "Sequence", "parent": 0,
                               "index": 9})
    return jsonl(records)


def own_parent(records: list[dict[str, Any]]) -> str:
    records[1]["tree_added"] = [{"id": 999, "name": "me", "kind": "X", "parent": 999,
                                 "index": 0}]
    return jsonl(records)


def torn_middle(records: list[dict[str, Any]]) -> str:
    text = jsonl(records).splitlines(keepends=True)
    text[5] = text[5][: len(text[5]) // 2] + "\n"
    return "".join(text)


DEEP = "[" * 100_000 + "]" * 100_000
DIGITS = "7" * 5000
BAD_TRACES = [
    ("a list where sensors goes", set_key(3, "sensors", [1, 2]), "sensors"),
    ("strings in odom", set_key(3, "sensors.odom", ["a", "b", "c"]), "sensors.odom[0]"),
    ("a number for truth", set_key(3, "truth", 5), "truth"),
    ("a number for events", set_key(3, "events", 7), "events"),
    ("a number for a planned route", route_is(3), "events[0].route"),
    ("a route through a node not on the map", route_is(["A", "Q"]), "'Q' is not a node"),
    ("garbage in tree", set_key(0, "tree", ["x", 1]), "tree[0]"),
    ("garbage in changes", set_key(2, "changes", [1]), "changes"),
    ("a status that is not one", set_key(2, "changes", {"0": {"x": 1}}), "changes.0"),
    ("a 5,000-digit whole number", set_key(3, "tick", None, DIGITS), "5000 characters"),
    ("a 5,000-digit number with a point", set_key(3, "t", None, DIGITS + ".5"),
     "5002 characters"),
    ("1e999 (out of range)", set_key(3, "t", None, "1e999"), "out of range"),
    ("100,000-deep nesting", set_key(3, "line", None, DEEP), "nested deeper"),
    ("NaN t", set_key(3, "t", None, "NaN"), "NaN is not a number"),
    ("a string t", set_key(3, "t", "0.5"), "t: expected a number, got a string"),
    ("a tree reusing the root's id", root_id_reused, "id 0 is given twice"),
    ("a node that is its own parent", own_parent, "parent 999 is not in the tree"),
    ("a map that is a list", set_key(0, "map", [1]), "map: expected an object"),
    ("map nodes with string coordinates", set_key(0, "map.nodes", {"A": ["x", 0]}),
     "map.nodes.A[0]"),
    ("an obstacle without a shape", set_key(0, "map.obstacles", [{"center_mm": [0, 0]}]),
     "map.obstacles[0]"),
    ("a broken line in the middle", torn_middle, ":6: not a JSON record"),
    ("not UTF-8", lambda r: jsonl(r).encode()[:300] + b"\xff\xfe\n" + jsonl(r).encode(),
     ":1: not UTF-8"),
]


@pytest.fixture(scope="module")
def good_records(dg_cli_run: Any) -> list[dict[str, Any]]:
    return dg_cli_run[1]


@pytest.mark.parametrize("mutate,expect", [pytest.param(m, e, id=n) for n, m, e in BAD_TRACES])
def test_a_bad_trace_is_one_line_and_exit_2(mutate: Mutate, expect: str,
                                            good_records: list[dict[str, Any]],
                                            tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    trace = tmp_path / "bad.jsonl"
    data = mutate(json.loads(json.dumps(good_records)))
    if isinstance(data, bytes):
        trace.write_bytes(data)
    else:
        trace.write_text(data)
    code, err, cpu = run_cli(["replay", str(trace), "-o", str(tmp_path / "run.html")], capsys)
    one_error(code, err, cpu, f"{trace}:", expect)
    assert not (tmp_path / "run.html").exists()


@pytest.mark.parametrize("out", ["run.html", "run.mcap"])
def test_a_trace_torn_by_a_full_disk_replays_up_to_its_last_whole_record(
        out: str, good_records: list[dict[str, Any]], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """The disk filled up while the run wrote its last record: the whole records before it
    replay; one warning names the line."""
    if out.endswith(".mcap"):
        pytest.importorskip("foxglove")
    text = jsonl(good_records)
    trace = tmp_path / "torn.jsonl"
    trace.write_text(text[: len(text) - 40])  # the last record is cut 40 bytes short
    args = ["-o", str(tmp_path / out)] if out.endswith(".html") else ["--mcap",
                                                                       str(tmp_path / out)]
    code, err, _ = run_cli(["replay", str(trace), *args], capsys)
    assert code == 0, err
    n = len(good_records)
    warnings = [line for line in err.splitlines() if line.startswith("gridbt: warning:")]
    assert warnings == [f"gridbt: warning: {trace}:{n}: the last record is cut short (the "
                        f"disk was full?); replaying the {n - 1} whole records before it"]
    assert f"({n - 1} ticks)" in err
    assert (tmp_path / out).stat().st_size > 0


# ----- item 6: files through one gate ----------------------------------------------------------
@pytest.fixture
def fifo(tmp_path: Path) -> Path:
    path = tmp_path / "pipe.jsonl"
    os.mkfifo(path)
    return path


def test_replay_and_vision_refuse_a_fifo(fifo: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """Nobody writes to the FIFO: the old readers blocked in open() forever."""
    import cv2
    import numpy as np

    image = tmp_path / "grey.png"
    cv2.imwrite(str(image), np.full((120, 160, 3), 128, np.uint8))
    for argv in (["replay", str(fifo), "-o", str(tmp_path / "r.html")], ["vision", str(fifo)],
                 ["vision", str(image), "--calib", str(fifo)],
                 ["run", mission_path("lab_a_to_i"), "--set", f"calibration={fifo}"]):
        code, err, cpu = run_cli(argv, capsys)
        one_error(code, err, cpu, f"{fifo}: is not a regular file")


@pytest.mark.parametrize("argv", [["replay", "/dev/zero", "-o", "{tmp}/r.html"],
                                  ["vision", "/dev/zero"], ["replay", "/dev/stdin", "--mcap",
                                                            "{tmp}/r.mcap"]],
                         ids=["replay /dev/zero", "vision /dev/zero", "replay /dev/stdin"])
def test_devices_are_refused_before_a_byte_is_read(argv: list[str], tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    if not os.path.exists(argv[1]):
        pytest.skip(f"no {argv[1]}")
    code, err, cpu = run_cli(argv, capsys)
    one_error(code, err, cpu, f"{argv[1]}: is not a regular file")


def test_a_trace_bigger_than_the_gate_is_refused_by_its_size(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from gridbt.telemetry.replay import records

    monkeypatch.setattr(records, "MAX_TRACE_BYTES", 1000)
    trace = tmp_path / "big.jsonl"
    trace.write_text('{"t": 0, "tick": 1}\n' * 100)
    code, err, cpu = run_cli(["replay", str(trace), "-o", str(tmp_path / "r.html")], capsys)
    one_error(code, err, cpu, "is 2000 bytes; files are read up to 1000 bytes")


NAME_TOO_LONG = "c" * 300 + ".yaml"


def test_a_calibration_name_too_long_for_the_filesystem_is_a_bad_input_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, err, cpu = run_cli(["run", mission_path("lab_a_to_i"), "--set",
                              f"calibration={NAME_TOO_LONG}"], capsys)
    one_error(code, err, cpu, "calibration", "File name too long")
    for argv in (["vision", str(tmp_path / NAME_TOO_LONG)],
                 ["replay", str(tmp_path / NAME_TOO_LONG), "-o", str(tmp_path / "r.html")]):
        code, err, cpu = run_cli(argv, capsys)
        one_error(code, err, cpu, "File name too long")


# ----- item 9: a secret typed in the wrong place is never echoed -------------------------------
SECRET = "Zq7-hunter2-Secret"
SECRETS = [
    ("the password typed as password_env", f"hardware.camera.password_env='{SECRET}'",
     "password_env: expected the name of an environment variable", "got text"),
    ("a mapping as password_env", f"hardware.camera.password_env={{pw: {SECRET}}}",
     "password_env: expected the name of an environment variable", "got a mapping"),
    ("a mapping as user", f"hardware.camera.user={{name: root, password: {SECRET}}}",
     "user: expected a user name (text) or null", "got a mapping"),
    ("a list as user", f"hardware.camera.user=[root, {SECRET}]", "user: expected a user name",
     "got a list"),
    ("broken YAML as password_env", f"hardware.camera.password_env='{SECRET}", "not valid YAML",
     "--set hardware.camera.password_env"),
]


@pytest.mark.parametrize("where", ["--set", "file"])
@pytest.mark.parametrize("setting,expected,got", [pytest.param(s, e, g, id=n)
                                                  for n, s, e, g in SECRETS])
def test_a_secret_in_the_wrong_place_is_never_echoed(
        setting: str, expected: str, got: str, where: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """The message says what kind of value was expected and came, never the value."""
    import yaml

    mission = mission_path("lab_robotino_serial")
    if where == "file":
        if "not valid YAML" in expected:
            pytest.skip("a --set value only")
        data = yaml.safe_load(Path(mission).read_text())
        key, _, value = setting.partition("=")
        data["hardware"]["camera"][key.rsplit(".", 1)[1]] = yaml.safe_load(value)
        data["grid"] = str(Path(mission).parent / data["grid"])
        data["calibration"] = str((Path(mission).parent / data["calibration"]).resolve())
        mission = str(tmp_path / "m.yaml")
        Path(mission).write_text(yaml.safe_dump(data))
        argv = ["run", mission]
    else:
        argv = ["run", mission, "--set", setting]
    code, err, cpu = run_cli([*argv, "--json"], capsys)
    one_error(code, err, cpu, expected, got)
    assert SECRET not in err and "Zq7" not in err


# ----- item 10: --foxglove on an address this machine does not have ------------------------------
@pytest.mark.parametrize("listen,expect", [
    ("192.0.2.1:8765", "this machine has no address 192.0.2.1"),  # TEST-NET-1 (RFC 5737)
    ("[2001:db8::1]:8765", "2001:db8::1"),                         # documentation (RFC 3849)
    ("224.0.0.1:8765", "is a multicast or broadcast address"),
])
def test_foxglove_on_an_address_not_ours_is_exit_2_before_anything_opens(
        listen: str, expect: str, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Checked with a bind (port 0), no packet sent: no live view is announced."""
    pytest.importorskip("foxglove")
    from gridbt.app import runner

    opened: list[bool] = []
    monkeypatch.setattr(runner, "open_robot", lambda *a, **k: opened.append(True))
    code, err, cpu = run_cli(["run", mission_path("lab_a_to_i"), "--foxglove", listen], capsys)
    one_error(code, err, cpu, f"--foxglove {listen}: ", expect)
    assert "live view" not in err and not opened


# ----- item 7: route graphs --------------------------------------------------------------------
def graph(n: int = 2, at_one_place: bool = False, **edge: Any) -> dict[str, Any]:
    """A Nav2 route graph: n nodes 1 m apart on a line (or all at one place but the first),
    one edge 0→1."""
    feats: list[dict[str, Any]] = [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates":
                                         [0.0 if at_one_place and i else float(i), 0.0]},
         "properties": {"id": i}} for i in range(n)]
    if at_one_place:
        feats[0]["geometry"]["coordinates"] = [1.0, 0.0]
    feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates":
                                                  [[0, 0], [1, 0]]},
                  "properties": {"id": 10**6, "startid": 0, "endid": 1, **edge}})
    return {"type": "FeatureCollection", "features": feats}


def named(name: str) -> dict[str, Any]:
    g = graph()
    g["features"][0]["properties"]["metadata"] = {"name": name}
    return g


def raw_number(where: str, digits: str) -> Callable[[], str]:
    def text() -> str:
        g = graph()
        if where == "id":
            g["features"][0]["properties"]["id"] = "@@"
        else:
            g["features"][0]["geometry"]["coordinates"] = ["@@", 0]
        return json.dumps(g).replace('"@@"', digits)
    return text


def with_action_arg(value: Any) -> dict[str, Any]:
    g = graph()
    g["features"][1]["properties"]["operations"] = {
        "s": {"type": "signal", "trigger": "NODE", "metadata": {"code": value}}}
    return g


BAD_GRAPHS = [
    ("a 5,000-digit id", raw_number("id", DIGITS), "features[0]: a number of 5000 characters"),
    ("a 5,000-digit coordinate", raw_number("xy", DIGITS),
     "features[0]: a number of 5000 characters"),
    ("a 5,000-digit coordinate with a point", raw_number("xy", DIGITS + ".5"),
     "features[0]: a number of 5002 characters"),
    ("a coordinate of 1e300 m", lambda: json.dumps(graph() | {"features": [
        {**graph()["features"][0], "geometry": {"type": "Point", "coordinates": [1e300, 0]}},
        *graph()["features"][1:]]}), "features[0].geometry.coordinates: 1e+300 is beyond"),
    ("a name with a newline and YAML", lambda: json.dumps(named("a\nb: [1, 2]\nc")),
     "features[0].properties.metadata.name: node 0: a node name is one line"),
    ("a name with a line separator", lambda: json.dumps(named("a\u2028b")),
     "features[0].properties.metadata.name"),
    ("9,500 nodes at one place, an edge between two", lambda: json.dumps(
        graph(9500, at_one_place=True) | {"features": [
            *graph(9500, at_one_place=True)["features"][:-1],
            {**graph()["features"][-1], "properties": {"id": 10**6, "startid": 2,
                                                         "endid": 3}}]},
        separators=(",", ":")), "features[9500]: edge 1000000: nodes 2 and 3 are at the "
     "same place"),
    ("a 30-digit action argument (the loader takes 18)", lambda: json.dumps(
        with_action_arg(10**29)), "would not load again, so it is not written"),
]


@pytest.mark.parametrize("make,expect", [pytest.param(m, e, id=n) for n, m, e in BAD_GRAPHS])
def test_a_bad_route_graph_is_refused_naming_the_feature(
        make: Callable[[], str], expect: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    src, out = tmp_path / "g.geojson", tmp_path / "g.yaml"
    src.write_text(make())
    code, err, cpu = run_cli(["grid", "import", str(src), "-o", str(out)], capsys)
    one_error(code, err, cpu, f"{src}: ", expect)
    assert not out.exists()  # nothing written that the loader would refuse


@pytest.mark.slow  # ~1.2 s of CPU alone: the 2 s bound is for a machine not shared 15 ways
def test_9500_nodes_at_one_place_import_in_bounded_time(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Quadratic name counting took 4 s here; the names are counted in one pass now and the
    file written loads again."""
    from gridbt.config.yamlfile import read_yaml
    from gridbt.world.gridfile import grid_from_data

    src, out = tmp_path / "g.geojson", tmp_path / "g.yaml"
    src.write_text(json.dumps(graph(9500, at_one_place=True), separators=(",", ":")))
    code, err, cpu = run_cli(["grid", "import", str(src), "-o", str(out)], capsys)
    assert code == 0, err
    assert cpu < CPU_S, f"{cpu:.2f} s of CPU"
    assert len(grid_from_data(read_yaml(out))) == 9500


@pytest.mark.parametrize("name", ["x: y", "- z", "#c", "&a", "*x", "[1, 2]", "{a: b}", "yes",
                                  "null", "007", "1e3", "~"])
def test_yaml_in_a_node_name_is_kept_as_the_name(name: str, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from gridbt.config.yamlfile import read_yaml
    from gridbt.world.gridfile import grid_from_data

    src, out = tmp_path / "g.geojson", tmp_path / "g.yaml"
    src.write_text(json.dumps(named(name)))
    code, err, _ = run_cli(["grid", "import", str(src), "-o", str(out)], capsys)
    assert code == 0, err
    assert grid_from_data(read_yaml(out)).names[0] == name
