"""Malformed mission files end in exit 2 with one bounded line, fast and in bounded memory,
whatever they hold; a property-based fuzz of the loader finds no other exception."""

from __future__ import annotations

import copy
import dataclasses
import os
import tracemalloc
from pathlib import Path
from typing import Any, get_type_hints

import py_trees
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gridbt.cli import main as cli
from gridbt.cli.common import MAX_MESSAGE
from gridbt.config.yamlfile import MAX_DEPTH, MAX_FILE_BYTES, read_yaml
from gridbt.errors import InputError
from gridbt.mission.loading import SECTIONS, load_mission, mission_from_data
from tests.conftest import examples, mission_path

GRIDS = Path(mission_path("lab_a_to_i")).parent / "grids"
HEAD = (f"grid: {GRIDS / 'lab3x3.yaml'}\nstart: {{node: A, heading: N}}\ngoal: {{node: I}}\n")
LAUGHS = "".join(f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]\n" for i in range(1, 10))


def _nested(depth: int) -> str:
    return "control: " + "[" * depth + "]" * depth + "\n"


#: (case, mission text or None for a special file, what the error says)
CASES: list[tuple[str, str | None, str]] = [
    ("a 400-digit whole number", HEAD + "sim: {seed: " + "9" * 400 + "}\n", "too large"),
    ("a 400-digit number for a float", HEAD + "control: {speed_mm_s: " + "9" * 400 + "}\n",
     "too large"),
    ("a 5000-digit number", HEAD + "sim: {seed: " + "7" * 5000 + "}\n", "too large"),
    ("an infinite float", HEAD + "control: {speed_mm_s: 1.0e+400}\n", "finite"),
    ("an edge written [[A], B, 1]", "grid: {nodes: {A: [0, 0], B: [0, 1000]}, "
     "edges: [[[A], B, 1]]}\nstart: {node: A, heading: N}\ngoal: {node: B}\n", "not a node"),
    ("a node position of three values", "grid: {nodes: {A: [0, 0, 0], B: [0, 1000]}, "
     "edges: [[A, B, 1]]}\nstart: {node: A, heading: N}\ngoal: {node: B}\n", "[x_mm, y_mm]"),
    ("nesting 40 deep", HEAD + _nested(MAX_DEPTH + 8), "nested deeper"),
    ("nesting 5000 deep", HEAD + _nested(5000), "nest"),
    ("a billion laughs", "l0: &l0 lol\n" + LAUGHS + HEAD + "name: *l9\n", "expands to more"),
    ("a recursive alias", HEAD + "name: &r [*r]\n", "recursive"),
    ("an explicit tag !!int x", HEAD + "sim: {seed: !!int x}\n", "explicit YAML tag !!int"),
    ("a python tag", HEAD + "name: !!python/object/apply:os.system [ls]\n", "explicit YAML tag"),
    ("a duplicate key", HEAD + "goal: {node: B}\n", "duplicate key 'goal'"),
    ("a duplicate key in a section", HEAD + "sim: {seed: 1, seed: 2}\n", "duplicate key 'seed'"),
    ("a negative seed", HEAD + "sim: {seed: -1}\n", "sim.seed: must be at least 0"),
    ("a tick rate of 1e-9 Hz", HEAD + "executive: {tick_hz: 1.0e-9}\n", "tick_hz: must be"),
    ("a physics step of 1e-300 s", HEAD + "sim: {body: {substep_s: 1.0e-300}}\n",
     "substep_s: must be"),
    ("vision rows outside the image", HEAD + "vision: {rows: [500, 55]}\n",
     "vision.rows: row 500 is outside the 160x120 image"),
    ("a 20000×20000 grid", "grid: {layout: {rows: 20000, cols: 20000}}\n"
     "start: {node: r0c0, heading: N}\ngoal: {node: r1c1}\n", "at most 1000000"),
    ("a key 1000 characters long", HEAD + "k" * 1000 + ": 1\n", "unknown key"),
    ("not UTF-8", None, "not UTF-8"),
    ("a 50 MB file", None, "bytes; files are read up to"),
    ("/dev/zero", None, "not a regular file"),
    ("a FIFO", None, "not a regular file"),
    ("a directory", None, "is a directory"),
    ("a symlink loop", None, "cannot read"),
    ("a grid path that is a symlink loop", None, "cannot read"),
]


def special(case: str, tmp: Path) -> str:
    """The path for a case that is not plain text."""
    path = tmp / "m.yaml"
    if case == "not UTF-8":
        path.write_bytes(HEAD.encode() + b"name: \xff\xfe\n")
    elif case == "a 50 MB file":
        path.write_text(HEAD)
        os.truncate(path, 50 * 1024 * 1024)  # sparse: the size is what is refused
    elif case == "/dev/zero":
        return "/dev/zero"
    elif case == "a FIFO":
        os.mkfifo(path)
    elif case == "a directory":
        path.mkdir()
    elif case == "a symlink loop":
        os.symlink(tmp / "loop2", tmp / "loop1")
        os.symlink(tmp / "loop1", tmp / "loop2")
        return str(tmp / "loop1")
    elif case == "a grid path that is a symlink loop":
        os.symlink(tmp / "loop2", tmp / "loop1")
        os.symlink(tmp / "loop1", tmp / "loop2")
        path.write_text("grid: loop1\nstart: {node: A, heading: N}\ngoal: {node: I}\n")
    return str(path)


@pytest.mark.timeout(30)
@pytest.mark.parametrize("case,text,needle", CASES, ids=[c[0] for c in CASES])
def test_malformed_missions_exit_2_with_one_bounded_line(
        case: str, text: str | None, needle: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    if text is None:
        path = special(case, tmp_path)
    else:
        path = str(tmp_path / "m.yaml")
        Path(path).write_text(text)
    tracemalloc.start()
    try:
        code = cli.main(["plan", path])
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gridbt: error: "), err
    assert len(lines[0]) <= len("gridbt: error: ") + MAX_MESSAGE
    assert needle in lines[0], lines[0]
    assert "Traceback" not in err and "internal error" not in err
    assert peak < 64 * 1024 * 1024, f"{peak / 1e6:.0f} MB"  # bounded memory


def test_a_bad_set_value_is_held_to_the_same_rules(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["plan", mission_path("lab_a_to_i"), "--set", "sim.seed=!!int x"]) == 2
    err = capsys.readouterr().err
    assert "--set sim.seed" in err and "explicit YAML tag" in err


def test_a_bad_run_moves_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`run` refuses the same inputs before anything is opened or ticked."""
    path = tmp_path / "m.yaml"
    path.write_text(HEAD + "executive: {tick_hz: 1.0e-9}\n")
    trace = tmp_path / "t.jsonl"
    assert cli.main(["run", str(path), "--trace", str(trace)]) == 2
    assert not trace.exists()
    assert "tick_hz" in capsys.readouterr().err


def test_anchors_and_merge_keys_within_bounds_still_load(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(HEAD + "control: &c {speed_mm_s: 150}\nreplan: {max: &n 3}\n"
                    "guards: {obstacle_debounce: *n}\n")
    m = load_mission(path)
    assert m.control.speed_mm_s == 150 and m.guards.obstacle_debounce == 3


def test_the_file_limit_is_documented_and_a_file_at_it_loads(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    body = HEAD + "name: x\n"
    path.write_text(body + "#" * (MAX_FILE_BYTES - len(body) - 1) + "\n")
    assert path.stat().st_size == MAX_FILE_BYTES
    assert read_yaml(path)["name"] == "x"
    text = Path(mission_path("lab_a_to_i")).parent.parent / "docs" / "mission-reference.md"
    assert "1 MiB" in text.read_text() or str(MAX_FILE_BYTES) in text.read_text()


# ----- property-based: mutate the lab mission anywhere, or feed the reader any text -----
def _key_paths(cls: type, prefix: str) -> list[str]:
    out = []
    hints = get_type_hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}.{f.name}"
        out.append(key)
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp) and isinstance(tp, type):
            out += _key_paths(tp, key)
    return out


KEY_PATHS = sorted({p for name, cls in SECTIONS.items() for p in _key_paths(cls, name)}
                   | {"name", "grid", "start", "goal", "planner", "robot", "calibration",
                      "obstacles", "start.node", "start.heading", "goal.node", "goal.heading",
                      "grid.layout", "grid.nodes", "grid.edges", "grid.weights"})
LAB = yaml.safe_load(Path(mission_path("lab_a_to_i")).read_text())
LAB["grid"] = yaml.safe_load((GRIDS / "lab3x3.yaml").read_text())

_scalar = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**30), 10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
    st.sampled_from(["A", "I", "N", "S", 90, -1, 0, 1e-300, 1e300, "dijkstra", "box",
                     "cylinder", "wait", "auto", "sim", "robotino", "ea09", "vapix", [35, 55],
                     {"node": "I"}, {"rows": 3, "cols": 3}]))
_value = st.recursive(_scalar, lambda inner: st.one_of(
    st.lists(inner, max_size=4),
    st.dictionaries(st.one_of(st.sampled_from(["node", "heading", "driver", "shape", "use",
                                               "rows", "cols", "A", "B"]), st.text(max_size=4)),
                    inner, max_size=4)), max_leaves=12)
FUZZ = settings(max_examples=examples(300), deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _set(data: dict[str, Any], dotted: str, value: Any) -> None:
    node: Any = data
    parts = dotted.split(".")
    for part in parts[:-1]:
        if not isinstance(node.get(part), dict):
            node[part] = {}
        node = node[part]
    node[parts[-1]] = value


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(KEY_PATHS), _value), min_size=1, max_size=4))
def test_fuzz_mission_values(changes: list[tuple[str, Any]]) -> None:
    py_trees.blackboard.Blackboard.clear()
    data = copy.deepcopy(LAB)
    for key, value in changes:
        _set(data, key, value)
    try:
        mission_from_data(data, Path(mission_path("lab_a_to_i")))
    except InputError as exc:
        assert "\n" not in str(exc).strip()


_yamlish = st.text(alphabet=st.sampled_from(list("ab:-[]{},&*!%|>'\"#\n 0123456789.eE+")),
                   max_size=120)


@FUZZ
@given(_yamlish)
def test_fuzz_mission_text(text: str) -> None:
    path = Path(os.environ.get("TMPDIR", "/tmp")) / f"gridbt-fuzz-{os.getpid()}.yaml"
    path.write_text(HEAD + text)
    try:
        load_mission(path)
    except InputError:
        pass
    finally:
        path.unlink()
