"""Mission files: the lab mission, headings, inline grids, --set overrides, one-line errors."""

from pathlib import Path

import pytest

from gridbt.errors import ConfigError
from gridbt.mission.loading import heading_name, load_mission, mission_from_data, parse_heading

ROOT = Path(__file__).resolve().parents[2]
LAB = ROOT / "missions" / "lab_a_to_i.yaml"
INLINE = {"layout": {"rows": 2, "cols": 2}}


def test_lab_mission_values():
    m = load_mission(LAB)
    assert m.name == "Lab, A to I" and m.grid.name == "lab3x3"
    assert m.start.node == "A" and m.start.heading == 90.0
    assert m.goal.node == "I" and m.goal.heading is None
    assert m.planner == "dijkstra" and m.robot == "sim"
    assert m.control.speed_mm_s == 600 and m.control.turn_speed_deg_s == 180
    assert m.base_dir == LAB.parent


@pytest.mark.parametrize(("value", "deg"), [("N", 90), ("e", 0), (" S ", 270), ("W", 180),
                                            (45, 45), (-90, 270), (450.0, 90)])
def test_headings(value, deg):
    assert parse_heading(value, "h") == deg


@pytest.mark.parametrize("value", ["NE", "", None, True, [90], float("nan"), float("inf")])
def test_bad_headings(value):
    with pytest.raises(ConfigError, match="is not a heading") as info:
        parse_heading(value, "start.heading")
    assert info.value.key == "start.heading"


def test_heading_names():
    assert heading_name(90) == "N" and heading_name(-90) == "S" and heading_name(45) == "45°"


def test_overrides_apply_before_validation():
    m = load_mission(LAB, ["goal.heading=S", "planner=greedy", "control.speed_mm_s=300",
                           "goal.node=F"])
    assert m.goal.heading == 270 and m.planner == "greedy" and m.control.speed_mm_s == 300
    assert m.goal.node == "F"
    with pytest.raises(ConfigError, match="goal.node: 'J' is not a node of grid lab3x3"):
        load_mission(LAB, ["goal.node=J"])


def test_inline_grid_and_short_forms():
    m = mission_from_data({"grid": INLINE, "start": {"node": "A", "heading": "E"}, "goal": "D"})
    assert m.goal.node == "D" and m.name == "mission" and len(m.grid) == 4
    assert m.planner == "dijkstra"


def test_inline_grid_errors_are_nested_under_grid():
    with pytest.raises(ConfigError) as info:
        mission_from_data({"grid": {"layout": {"rows": 0, "cols": 2}}, "start": "A",
                           "goal": "B"})
    assert info.value.key == "grid.layout.rows"


@pytest.mark.parametrize(("data", "key"), [
    ({"start": {"node": "A", "heading": "N"}, "goal": "B"}, "grid"),
    ({"grid": INLINE, "goal": "B"}, "start"),
    ({"grid": INLINE, "start": "A", "goal": "B"}, "start.heading"),
    ({"grid": INLINE, "start": {"node": "A", "heading": "N", "x": 1}, "goal": "B"}, "start.x"),
    ({"grid": INLINE, "start": {"node": "A", "heading": "N"}, "goal": {"heading": "N"}},
     "goal.node"),
    ({"grid": INLINE, "start": {"node": "A", "heading": "N"}, "goal": "B", "planer": 1},
     "planer"),
    ({"grid": INLINE, "start": {"node": "A", "heading": "N"}, "goal": "B", "planner": "x"},
     "planner"),
    ({"grid": 5, "start": {"node": "A", "heading": "N"}, "goal": "B"}, "grid"),
    ({"grid": INLINE, "start": {"node": "A", "heading": "N"}, "goal": "B", "name": 3}, "name"),
    ({"grid": INLINE, "start": {"node": "A", "heading": "N"}, "goal": "B",
      "control": {"speed_mm_s": 0}}, "control.speed_mm_s"),
    ({"grid": INLINE, "start": {"node": "A", "heading": "N"}, "goal": "B",
      "control": {"sped_mm_s": 1}}, "control.sped_mm_s"),
])
def test_bad_missions_name_the_key(data, key):
    with pytest.raises(ConfigError) as info:
        mission_from_data(data)
    assert info.value.key == key
    assert "\n" not in str(info.value)


def test_errors_name_the_file(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("grid: grids/none.yaml\nstart: {node: A, heading: N}\ngoal: {node: B}\n",
                    encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_mission(path)
    assert str(info.value).startswith(f"{path}: grid: grids/none.yaml: file not found")
    path.write_text("[1, 2]\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="must be a mapping at the top level"):
        load_mission(path)
    with pytest.raises(ConfigError, match="--set: expected KEY=VALUE"):
        load_mission(LAB, ["planner"])
