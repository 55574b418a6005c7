"""The live display: screens that fit the terminal, golden screens of the lab mission.

Golden screens live in tests/operator/golden/; after a deliberate change of the screen,
rewrite them with `GRIDBT_UPDATE_GOLDEN=1 python -m pytest tests/operator/test_display.py`
and read the diff.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import py_trees
import pytest
from rich.console import Console
from rich.text import Text

from gridbt.app.runner import RunOptions, run_mission
from gridbt.bt.context import Operator
from gridbt.executive.loop import OperatorScript
from gridbt.mission.loading import load_mission
from gridbt.operator.display import (
    KeyReader,
    LiveDisplay,
    StatusMemory,
    grid_sketch,
    render_screen,
    screen_text,
)
from gridbt.world.grid import Grid
from tests.conftest import mission_path

GOLDEN = Path(__file__).parent / "golden"
SIZES = [(80, 24), (120, 40), (160, 50)]


def shots(mission_path: str, times: list[float], script=None, sets=None):
    """Run a mission; at each mission time, the screens at every size and what was active."""
    py_trees.blackboard.Blackboard.clear()
    mission = load_mission(mission_path, sets)
    memory = StatusMemory()
    todo = sorted(times)
    out = []

    def grab(rec):
        memory.update(rec.tree)
        if todo and rec.t >= todo[0] - 1e-9:
            todo.pop(0)
            screens = {size: render_screen(rec, *size, memory) for size in SIZES}
            names = [b.name for b in rec.tree.iterate()]
            out.append((rec.active, rec.sensors.battery_v, screens, names))

    steps = list(script or []) + [(max(times) + 0.1, "quit")]   # stop once the shots are in
    observers = [OperatorScript(steps), grab]
    summary, _ = run_mission(mission, RunOptions(observers=observers))
    return summary, out


def plain(screen: Text) -> str:
    return "\n".join(line.rstrip() for line in screen.plain.split("\n"))


@pytest.fixture(scope="module")
def lab_shots():
    summary, out = shots(mission_path("lab_a_to_i"), [3.0, 5.5])
    assert summary.reason == "quit" and len(out) == 2
    return out


def test_screens_fit_and_show_the_active_behaviour_and_battery(lab_shots):
    for active, battery, screens, _ in lab_shots:
        assert active.startswith(("Follow line", "Turn"))
        for (w, h), screen in screens.items():
            lines = screen.split("\n")
            assert len(lines) <= h, (w, h)
            assert max(line.cell_len for line in lines) <= w, (w, h)
            text = plain(screen)
            assert active in text, (w, h)
            assert f"battery {battery:.2f} V" in text, (w, h)
            for needle in ("RUNNING", "t ", "node ", "set-point", "line "):
                assert needle in text, (needle, w, h)


def test_the_whole_lab_tree_fits_at_120x40(lab_shots):
    for _, _, screens, names in lab_shots:
        for size in ((120, 40), (160, 50)):
            text = plain(screens[size])
            for name in names:
                assert name in text, (size, name)
        assert len(names) >= 24


def test_golden_screens(lab_shots):
    """The screens at 3 s (following D→G) and 5.5 s (turning at G), at every size."""
    update = os.environ.get("GRIDBT_UPDATE_GOLDEN") == "1"
    for (_, _, screens, _), t in zip(lab_shots, ("03s", "05s"), strict=True):
        for (w, h), screen in screens.items():
            path = GOLDEN / f"lab_{t}_{w}x{h}.txt"
            text = plain(screen) + "\n"
            if update:
                GOLDEN.mkdir(exist_ok=True)
                path.write_text(text, encoding="utf-8")
            assert path.read_text(encoding="utf-8") == text, (
                f"{path.name} differs; run with GRIDBT_UPDATE_GOLDEN=1 if the change is meant")


def test_paused_screen_keeps_finished_motions_done():
    summary, out = shots(mission_path("lab_a_to_i"), [3.5], script=[(3.0, "pause")])
    assert summary.reason == "quit"
    active, _, screens, _ = out[0]
    assert active == "Hold still"
    for (w, h), screen in screens.items():
        text = plain(screen)
        assert "PAUSED" in text
        assert "✓ Follow line A→D" in text, (w, h)    # finished before the pause
        assert "‖ Follow line D→G" in text, (w, h)    # interrupted: resumes there
        assert "· Turn right at G" in text, (w, h)


def test_replanned_route_is_the_one_shown():
    summary, out = shots(mission_path("lab_obstacle_dg"), [12.0])
    assert summary.replans == 1
    _, _, screens, _ = out[0]
    for size, screen in screens.items():
        text = plain(screen)
        assert "Plan route  re-planned 1×: D E F I" in text, size
        assert "A D G H I" not in text, size
        assert "╎" in text, size  # the blocked edge D–G on the sketch


def test_small_screens_fold_the_route_into_counts():
    summary, out = shots(mission_path("floor10x10_obstacles"), [40.0])
    active, battery, screens, _ = out[0]
    text = plain(screens[(80, 24)])
    assert active in text and f"battery {battery:.2f} V" in text
    assert "done" in text and "more:" in text
    assert len(text.split("\n")) <= 24


def test_sketch_labels_rows_and_columns():
    grid = Grid.from_layout(10, 10, name="floor")
    text = grid_sketch(grid, ["r0c0", "r0c1"], {"r0c0"}, (1500.0, 0.0), cell=(3, 1)).plain
    lines = text.split("\n")
    assert [ln.split()[0] for ln in lines[:-1]] == [f"r{i}" for i in range(9, -1, -1)]
    assert lines[-1].split() == [f"c{j}" for j in range(10)]
    assert "●" in text and "r9c" not in text
    lab = load_mission(mission_path("lab_a_to_i")).grid
    lines = grid_sketch(lab, ["A", "D", "G", "H", "I"], {"A"}, (0.0, 500.0)).plain.split("\n")
    assert lines[0].split()[:2] == ["2", "G─────H─────I"]
    assert lines[-2].split()[:2] == ["0", "A─────B─────C"] and lines[-1].split() == ["0", "1", "2"]


def test_live_display_draws_on_a_console():
    py_trees.blackboard.Blackboard.clear()
    mission = load_mission(mission_path("lab_a_to_i"))
    display = LiveDisplay(fps=1000.0, size=(80, 24))
    drawn = []

    def grab(rec):
        display(rec)
        if rec.tick % 100 == 1:
            console = Console(file=io.StringIO(), width=80, force_terminal=False)
            console.print(display.render(rec))
            drawn.append(console.file.getvalue())

    summary, _ = run_mission(mission, RunOptions(observers=[OperatorScript([(6.0, "quit")]),
                                                            grab]))
    assert summary.reason == "quit"
    assert all(len(d.splitlines()) <= 23 for d in drawn)
    assert "Follow line" in drawn[1] and "battery" in drawn[1]


def test_screen_text_is_plain():
    py_trees.blackboard.Blackboard.clear()
    mission = load_mission(mission_path("lab_a_to_i"))
    seen = []
    run_mission(mission, RunOptions(observers=[
        OperatorScript([(3.0, "quit")]),
        lambda rec: seen.append(screen_text(rec, 80, 24)) if rec.tick == 50 else None]))
    assert seen and "\x1b" not in seen[0] and "Follow line A→D" in seen[0]


def test_keys_drive_the_operator():
    op = Operator()
    keys = KeyReader(op, stream=io.StringIO())
    keys.handle(" ")
    assert op.paused
    keys.handle("p")
    assert not op.paused
    keys.handle("q")
    assert op.quit_requested
    keys.start()  # not a terminal: no thread, nothing to restore
    keys.close()
