"""Unit tests of the example plugins with gridbt.testing (its pytest plugin gives the fixtures
`robot`, `fake_base`, `blackboard`, ...). Run: `python -m pytest test_mylab.py`."""

from __future__ import annotations

import json

from mylab.actions import MarkVisit
from mylab.conditions import FrontCloser
from mylab.guards import BatteryBelow

from gridbt.bt import NAV, Status
from gridbt.testing import tick, tick_until


def test_front_closer_is_a_question_on_the_forward_sensors(robot, fake_base):
    near = FrontCloser(name="Front closer than 0.3 m?", distance_m=0.3)
    near.setup(context=robot)
    assert tick(near) == Status.FAILURE          # nothing in range
    fake_base.at(0.0, front_m=0.2)
    assert tick(near) == Status.SUCCESS
    assert fake_base.commands == []              # a condition only reads


def test_battery_below_trips_after_its_hold_time(robot, fake_base, virtual_clock):
    guard = BatteryBelow(name="Battery below 23 V?", min_v=23.0, hold_s=1.0)
    guard.setup(context=robot)
    fake_base.at(2.0, battery_v=22.5)            # the battery sags at t = 2 s
    tick_until(guard, lambda b: b.status == Status.SUCCESS, max_ticks=100)
    assert virtual_clock.now() >= 3.0            # 2 s, then held below for 1 s


def test_mark_visit_appends_where_the_robot_stands(robot, blackboard, tmp_path):
    path = tmp_path / "visits.jsonl"
    action = MarkVisit(name="Mark visit", path=str(path))
    action.setup(context=robot)
    NAV.read(blackboard).node = "H"
    assert tick(action) == Status.SUCCESS
    assert json.loads(path.read_text())["node"] == "H"
    assert [e["event"] for e in robot.events] == ["visit marked"]
