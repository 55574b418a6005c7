"""The first hour, second look (issue #28): what a new user trips over, each checked from
the command line as they would meet it.

- `gridbt ctl SOCKET status` before the first tick reads `starting`, `-`, never `None`;
- `gridbt replay -o DIR` says it is a folder (as `run` and `dot` do), a GIF shows its
  progress (frames done / total);
- a Nav2 export → import round trip keeps the grid's name;
- a grid file given as a mission says so, names the missions that use it and shows one
  that would;
- a misspelt key gets the key meant (`did you mean speed_mm_s?`), and a long list of known
  keys is given closest first so that a cut never hides it;
- the hardware plot names its cross-track series one way on the axis and in the legend;
  README and the replay page say that a guard's FAILURE means it did not trip;
- docs/grids.md shows a Nav2 node feature with `operations.*.metadata.wait_for` that
  imports as a wait, and the import says where it looked for a missing one;
- README's "Next steps" follow the two set-up commands, and every mission and command in
  them exists.
"""

from __future__ import annotations

import dataclasses
import io
import json
import re
import shutil
import typing
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import py_trees
import pytest
import yaml

from gridbt.app.runner import RunOptions, run_mission, run_picture
from gridbt.bt.context import Operator
from gridbt.cli import main as cli
from gridbt.cli.common import MAX_MESSAGE, progress_printer
from gridbt.config import schema
from gridbt.errors import ConfigError
from gridbt.mission.loading import SECTIONS, load_mission
from gridbt.operator.channel import ControlServer
from gridbt.telemetry.plot import figure_run
from gridbt.world.gridfile import load_grid
from tests.conftest import LAB, MISSIONS, ROOT

LAB_GRID = MISSIONS / "grids" / "lab3x3.yaml"


@pytest.fixture
def dg_trace(dg_cli_run: tuple[Any, ...]) -> Path:
    """The trace of the lab obstacle mission (run once for the session, conftest)."""
    return Path(dg_cli_run[3])


def error_line(capsys: pytest.CaptureFixture[str]) -> str:
    """The one error line of a command that exited 2."""
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gridbt: error: "), lines
    return lines[0].removeprefix("gridbt: error: ")


# ----- item 2: ctl status reads for a person from the start -----------------------------------
@pytest.mark.usefixtures("no_leaked_threads")
def test_status_before_the_first_tick_is_starting_never_none(
        capsys: pytest.CaptureFixture[str]) -> None:
    with ControlServer(Operator()) as server:   # a run that has not ticked yet
        assert server.path is not None
        assert cli.main(["ctl", server.path, "status"]) == 0
        line = capsys.readouterr().out.strip()
        assert line == "starting: -, last -, next -"
        assert "None" not in line
        assert cli.main(["ctl", server.path, "status", "--json"]) == 0
        reply = json.loads(capsys.readouterr().out)
        assert reply["state"] == "starting" and reply["last_node"] is None  # JSON's null


# ----- item 5: replay -o -------------------------------------------------------------------------
@pytest.mark.parametrize("args,needle", [
    (["-o", "{d}"], "-o {d}: is a folder, expected a file name"),
    (["-o", "{d}/no/run.gif"], "-o {d}/no/run.gif: folder {d}/no does not exist"),
    (["-o", "{d}/run"], "-o {d}/run: no file type suffix (use .html, .htm, .gif)"),
    (["-o", "{d}/run.mcap"], "-o {d}/run.mcap: MCAP is written with --mcap {d}/run.mcap"),
    (["--mcap", "{d}"], "--mcap {d}: is a folder, expected a file name"),
])
def test_replay_outputs_are_checked_as_run_and_dot_check_theirs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str],
        needle: str) -> None:
    trace = tmp_path / "t.jsonl"
    trace.write_text("")          # never read: the outputs are checked first
    argv = [a.format(d=tmp_path) for a in args]
    assert cli.main(["replay", str(trace), *argv]) == 2
    assert error_line(capsys) == needle.format(d=tmp_path)
    # the same folder as `gridbt run --plot` and `gridbt dot -o` say it
    assert cli.main(["dot", str(LAB), "-o", str(tmp_path)]) == 2
    assert error_line(capsys) == f"-o {tmp_path}: is a folder, expected a file name"


def test_a_gif_shows_its_progress(dg_trace: Path, tmp_path: Path,
                                  capsys: pytest.CaptureFixture[str],
                                  monkeypatch: pytest.MonkeyPatch) -> None:
    from gridbt.telemetry.replay import gif

    write = gif.write_gif
    monkeypatch.setattr(gif, "write_gif", lambda run, path, **kw: write(
        run, path, max_frames=8, dpi=40, **kw))       # a short GIF, the CLI's own path
    out = tmp_path / "run.gif"
    assert cli.main(["replay", str(dg_trace), "-o", str(out)]) == 0
    err = capsys.readouterr().err.splitlines()
    # not a terminal: a line at each quarter, then what was written
    assert err == [f"-o {out}: 2/8 frames", f"-o {out}: 4/8 frames", f"-o {out}: 6/8 frames",
                   f"wrote {out} (8 frames)"]


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_on_a_terminal_is_one_line_rewritten_and_wiped() -> None:
    term = Terminal()
    progress = progress_printer("-o run.gif", "frames", term)
    for done in range(1, 4):
        progress(done, 3)
    text = term.getvalue()
    assert text.split("\r")[1:] == ["-o run.gif: 1/3 frames", "-o run.gif: 2/3 frames",
                                    " " * len("-o run.gif: 3/3 frames"), ""]
    assert "\n" not in text
    log = io.StringIO()
    quarters = progress_printer("x.gif", "frames", log)
    for done in range(1, 91):
        quarters(done, 90)
    assert log.getvalue().splitlines() == ["x.gif: 23/90 frames", "x.gif: 45/90 frames",
                                           "x.gif: 68/90 frames"]


# ----- item 6: Nav2 round trip keeps the name ----------------------------------------------------
@pytest.mark.parametrize("name", ["graph", "lab3x3", "Halle 2 (Nord)"])
def test_export_then_import_keeps_the_grid_name(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str) -> None:
    grid = yaml.safe_load(LAB_GRID.read_text())
    grid["name"] = name
    src = tmp_path / "mine.yaml"
    src.write_text(yaml.safe_dump(grid))
    geo, back = tmp_path / "mine.geojson", tmp_path / "other_file_name.yaml"
    assert cli.main(["grid", "export", str(src), "-o", str(geo)]) == 0
    assert json.loads(geo.read_text())["name"] == name
    assert cli.main(["grid", "import", str(geo), "-o", str(back)]) == 0
    assert f"{back}: grid {name}, 9 nodes, 24 edges" in capsys.readouterr().out
    assert load_grid(back).name == name


def test_a_collection_without_a_name_is_named_after_the_output(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    geo, back = tmp_path / "g.geojson", tmp_path / "hall.yaml"
    assert cli.main(["grid", "export", str(LAB_GRID), "-o", str(geo)]) == 0
    obj = json.loads(geo.read_text())
    for unnamed in (None, "", "  "):
        if unnamed is None:
            obj.pop("name", None)
        else:
            obj["name"] = unnamed
        geo.write_text(json.dumps(obj))
        assert cli.main(["grid", "import", str(geo), "-o", str(back)]) == 0
        assert load_grid(back).name == "hall"
    capsys.readouterr()


# ----- item 7: a grid file as a mission ----------------------------------------------------------
def test_a_grid_file_given_as_a_mission_says_so_and_shows_the_mission(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    for cmd in ("run", "plan", "dot"):
        assert cli.main([cmd, "missions/grids/lab3x3.yaml"]) == 2
        line = error_line(capsys)
        assert line.startswith("missions/grids/lab3x3.yaml: a grid file (it has `layout`), "
                               "not a mission; missions that use it: missions/"), line
        assert "unknown key" not in line and len(line) <= MAX_MESSAGE
    users = sorted(p.name for p in MISSIONS.glob("*.yaml")
                   if yaml.safe_load(p.read_text()).get("grid") == "grids/lab3x3.yaml")
    assert f"missions/{users[0]} and {len(users) - 1} more (gridbt run missions/{users[0]})" \
        in line
    # the mission it shows, written beside a copy of the grid, plans A → I
    example = re.search(r"a mission beside it would say (\{.*\})$", line)
    assert example, line
    assert yaml.safe_load(example.group(1)) == {
        "grid": "lab3x3.yaml", "start": {"node": "A", "heading": "N"}, "goal": {"node": "I"}}
    shutil.copy(LAB_GRID, tmp_path / "lab3x3.yaml")
    (tmp_path / "m.yaml").write_text(example.group(1) + "\n")
    assert cli.main(["plan", str(tmp_path / "m.yaml"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["route"] == list("ADGHI")
    # a grid of the other form, with no mission near it: its own node names
    (tmp_path / "two.yaml").write_text("nodes: {P: [0, 0], Q: [1000, 0]}\n"
                                       "edges: [[P, Q, 1, {both: true}]]\n")
    assert cli.main(["plan", str(tmp_path / "two.yaml")]) == 2
    assert error_line(capsys) == (
        f"{tmp_path / 'two.yaml'}: a grid file (it has `nodes`), not a mission; a mission "
        "beside it would say {grid: two.yaml, start: {node: P, heading: N}, goal: {node: Q}}")


def test_a_mission_that_lacks_its_grid_is_not_taken_for_a_grid(tmp_path: Path) -> None:
    (tmp_path / "m.yaml").write_text("nodes: {A: [0, 0]}\nstart: {node: A, heading: N}\n")
    with pytest.raises(ConfigError, match=r"m.yaml: nodes: a grid key: a mission's grid goes "
                       r"under `grid:` \(a grid file's path, or the grid's keys below it\)$"):
        load_mission(tmp_path / "m.yaml")


# ----- item 8: misspelt keys ---------------------------------------------------------------------
def sections() -> dict[str, type]:
    """Every mission section and every section inside one, by its key path."""
    out: dict[str, type] = {}

    def walk(cls: type, key: str) -> None:
        out[key] = cls
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(typing.cast(Any, cls)):
            tp = hints[f.name]
            for arg in typing.get_args(tp) or (tp,):
                if dataclasses.is_dataclass(arg) and isinstance(arg, type):
                    walk(arg, f"{key}.{f.name}" if f"{key}.{f.name}" not in out
                         else f"{key}.{f.name}[{arg.__name__}]")

    for key, cls in SECTIONS.items():
        walk(cls, key)
    return out


SECTION_KEYS = sections()


@pytest.mark.parametrize("key", sorted(SECTION_KEYS))
def test_every_key_of_every_section_misspelt_gets_the_key_meant(key: str) -> None:
    cls = SECTION_KEYS[key]
    fields = [f.name for f in dataclasses.fields(typing.cast(Any, cls)) if f.init]
    for name in fields:
        if len(name) < 4:
            continue
        for typo in (name[0] + name[2:], name[:2] + name[3] + name[2] + name[4:],
                     name.upper().replace("_", "-")):
            if typo in fields:      # a doubled letter swapped: no typo at all
                continue
            with pytest.raises(ConfigError) as err:
                schema.load(cls, {typo: 1}, key)
            msg = err.value.message
            assert msg.startswith(f"unknown key; did you mean {name}? (known"), (typo, msg)
            listed = msg.split("(known", 1)[1]
            assert re.search(rf"\b{re.escape(name)}\b", listed), msg   # never hidden
            assert len(str(err.value)) <= MAX_MESSAGE - 60, msg   # room for the file name


def test_a_misspelt_key_on_the_command_line_and_in_the_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["plan", str(LAB), "--set", "control.sped_mm_s=300"]) == 2
    line = error_line(capsys)
    assert line.startswith(f"{LAB}: control.sped_mm_s: unknown key; did you mean speed_mm_s? "
                           "(known, closest first: speed_mm_s, ")
    assert line.endswith("more; docs/mission-reference.md lists them all)")
    assert "…" not in line                                   # nothing cut by the one-line bound
    # a short list is given whole, in its own order
    assert cli.main(["plan", str(LAB), "--set", "guards.batery_min_v=20"]) == 2
    guards = [f.name for f in dataclasses.fields(SECTION_KEYS["guards"])]
    assert error_line(capsys).endswith(
        "guards.batery_min_v: unknown key; did you mean battery_min_v? (known: "
        f"{', '.join(guards)})")
    # nothing close: no guess, the list alone
    assert cli.main(["plan", str(LAB), "--set", "sim.qqq=1"]) == 2
    assert error_line(capsys).endswith(
        "sim.qqq: unknown key (known: seed, renderer, physics, body, camera, battery, "
        "sensors, faults, obstacles, node_jitter_mm, start_error, floor, operator_script)")
    # the top level, a pose, a grid file, an edge's options and an edge class
    text = LAB.read_text()
    (tmp_path / "grids").mkdir()
    shutil.copy(LAB_GRID, tmp_path / "grids")
    for wrong, needle in (
            (text.replace("planner:", "planer:"), "planer: unknown key; did you mean planner?"),
            (text.replace("heading:", "heding:", 1),
             "start.heding: unknown key; did you mean heading? (known: node, heading, "
             "from_marker)")):
        (tmp_path / "m.yaml").write_text(wrong)
        assert cli.main(["plan", str(tmp_path / "m.yaml")]) == 2
        assert needle in error_line(capsys)
    for grid, needle in (
            ("name: g\nlayuot: {rows: 2, cols: 2}\n", "layuot: unknown key; did you mean "
                                                      "layout?"),
            ("layout: {rows: 2, colls: 2}\n", "layout.colls: unknown key; did you mean cols?"),
            ("nodes: {A: [0, 0], B: [1000, 0]}\nedges: [[A, B, 1, {bothh: true}]]\n",
             "edges[0].bothh: unknown key; did you mean both?"),
            ("layout: {rows: 2, cols: 2}\nedge_rules: [{edge: [A, B], one-way: true}]\n",
             "edge_rules[0].one-way: unknown key; did you mean one_way?"),
            ("layout: {rows: 2, cols: 2}\nedge_classes: {door: {penalti: 1}}\n",
             "edge_classes.door.penalti: unknown key; did you mean penalty?")):
        (tmp_path / "g.yaml").write_text(grid)
        with pytest.raises(ConfigError, match=re.escape(needle)):
            load_grid(tmp_path / "g.yaml")


# ----- item 9: one name on the plot; a guard's FAILURE -------------------------------------------
def test_the_hardware_plot_names_its_line_offset_once() -> None:
    py_trees.blackboard.Blackboard.clear()
    mission = load_mission(LAB)
    summary, ex = run_mission(mission, RunOptions())
    assert summary.status == "SUCCESS"
    for truth, name, legend in ((False, "line offset", "line offset (camera)"),
                                (True, "cross-track", "cross-track (ground truth)")):
        fig = figure_run(run_picture(mission, ex, truth=truth))
        try:
            red = [a for a in fig.axes[2:] if a.get_lines()
                   and a.get_lines()[0].get_color() == "tab:red"]
            assert len(red) == 1
            assert red[0].get_ylabel() == f"{name} (mm)"
            assert red[0].get_lines()[0].get_label() == legend
            texts = [t.get_text() for t in fig.axes[1].get_legend().get_texts()]
            assert texts[-1] == legend and all(name in t for t in texts[-1:])
        finally:
            plt.close(fig)


def test_readme_and_replay_page_say_a_failed_guard_did_not_trip(dg_trace: Path) -> None:
    from gridbt.telemetry.replay.page import render_page
    from gridbt.telemetry.replay.run import load_trace

    readme = " ".join((ROOT / "README.md").read_text().split())
    assert "A guard in red did **not** trip" in readme
    assert "a guard's ✘ FAILURE means that it did not trip" in readme
    page = render_page(load_trace(dg_trace))
    note = re.search(r'<p id="tree-note"[^>]*>(.*?)</p>', page, re.S)
    assert note and "A guard's ✘ FAILURE means it did not trip" in " ".join(
        note.group(1).split())
    # and it is so: on the lab run, driving A→D, every guard is FAILURE and the run goes on
    run = load_trace(dg_trace)
    tick = next(t for t in run.ticks if t.record.get("edge") == ["A", "D"])
    nodes = run.trees[tick.tree_version]
    guards = {n["name"]: tick.statuses.get(n["id"]) for n in nodes
              if n["name"].endswith(" guard")}
    assert set(guards) >= {"Collision guard", "Battery guard", "Quit guard", "Obstacle guard"}
    assert set(guards.values()) == {"FAILURE"} and tick.record["status"] == "RUNNING"
    assert run.ticks[-1].record["status"] == "SUCCESS"


# ----- item 10: docs/grids.md's Nav2 feature -----------------------------------------------------
def docs_features() -> list[dict[str, Any]]:
    text = (ROOT / "docs" / "grids.md").read_text()
    return [json.loads(block) for block in re.findall(r"```json\n(.*?)```", text, re.S)]


def test_the_nav2_feature_in_docs_grids_imports_as_a_wait(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    feats = docs_features()
    node = next(f for f in feats if f["geometry"]["type"] == "Point")
    assert node["properties"]["operations"]["stop"]["metadata"]["wait_for"] == 1.5
    edge = next(f for f in feats if f["geometry"]["type"] != "Point")
    other = {"type": "Feature", "geometry": {"type": "Point", "coordinates": [1.0, 2.0]},
             "properties": {"id": 7, "frame": "map"}}
    geo = tmp_path / "doc.geojson"
    geo.write_text(json.dumps({"type": "FeatureCollection", "features": [node, other, edge]}))
    assert cli.main(["grid", "import", str(geo), "-o", str(tmp_path / "doc.yaml")]) == 0
    assert "left out" not in capsys.readouterr().out
    grid = load_grid(tmp_path / "doc.yaml")
    assert grid.node_actions == {"G": [{"use": "wait", "args": {"seconds": 1.5}}]}
    assert grid.rule("G", "n7").speed_limit_pct == 50


@pytest.mark.parametrize("op,said", [
    ({"type": "stop", "trigger": "NODE", "wait_for": 5},
     "operations.stop.metadata.wait_for (seconds, 0 or more) is missing (a wait_for beside "
     "metadata is not read)"),
    ({"type": "stop", "trigger": "NODE", "metadata": {"wait_for": "5s"}},
     "operations.stop.metadata.wait_for (seconds, 0 or more) is '5s'"),
    ({"type": "stop", "trigger": "NODE"},
     "operations.stop.metadata.wait_for (seconds, 0 or more) is missing"),
])
def test_a_stop_without_its_wait_says_where_the_import_looked(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], op: dict, said: str) -> None:
    node, edge = docs_features()
    node["properties"]["operations"] = {"stop": op}
    other = {"type": "Feature", "geometry": {"type": "Point", "coordinates": [1.0, 2.0]},
             "properties": {"id": 7}}
    geo = tmp_path / "doc.geojson"
    geo.write_text(json.dumps({"type": "FeatureCollection", "features": [node, other, edge]}))
    assert cli.main(["grid", "import", str(geo), "-o", str(tmp_path / "doc.yaml")]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1:] == [f"left out: stop operation without a wait: {said}: node 6"]
    if "beside" in said:        # the line docs/grids.md shows is the one printed
        assert f"{out[1]}`" in " ".join((ROOT / "docs" / "grids.md").read_text().split())


# ----- item 11: README's next steps --------------------------------------------------------------
def readme_section(title: str) -> tuple[int, str]:
    text = (ROOT / "README.md").read_text()
    heads = [(m.start(), m.group(1)) for m in re.finditer(r"^## (.+)$", text, re.M)]
    for k, (at, name) in enumerate(heads):
        if name == title:
            end = heads[k + 1][0] if k + 1 < len(heads) else len(text)
            return k, text[at:end]
    raise AssertionError(f"README has no section {title!r}")


def test_next_steps_follow_the_two_commands_and_name_what_exists() -> None:
    two, _ = readme_section("The two commands")
    k, steps = readme_section("Next steps")
    assert k == two + 1
    commands = [ln.split("#")[0].strip() for ln in re.findall(r"^gridbt .*$", steps, re.M)]
    kinds = {c.split()[1] for c in commands}
    assert {"run", "replay", "dot", "hw"} <= kinds
    assert any("--plot" in c for c in commands)
    assert any("-o" in c and ".html" in c for c in commands if c.startswith("gridbt replay"))
    for c in commands:
        for word in c.split():
            if word.startswith("missions/"):
                assert (ROOT / word).is_file(), word
    obstacle = [w for c in commands for w in c.split() if "obstacle" in w]
    assert obstacle and yaml.safe_load((ROOT / obstacle[0]).read_text()).get("obstacles")
    parser = cli.build_parser()
    for c in commands:          # each one parses as the command line it shows
        argv = c.split()[1:]
        parser.parse_args(argv)
