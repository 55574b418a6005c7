"""The executive's safe-stop invariant, trace and summary, with fake behaviours and robot."""

from __future__ import annotations

import io
import json

import py_trees
import pytest
from py_trees.common import Status

from gridbt.bt.context import Operator, RobotContext
from gridbt.errors import BaseError
from gridbt.executive.loop import Executive
from gridbt.executive.scoring import point_line_distance
from gridbt.mission.loading import load_mission
from gridbt.testing import FakeBase, FakeCamera, VirtualClock
from tests.conftest import LAB


class Scripted(py_trees.behaviour.Behaviour):
    """Commands a velocity, then ends with `final` after `n` ticks (or raises)."""

    def __init__(self, n: int, final: Status | Exception) -> None:
        super().__init__("Scripted")
        self.n, self.final, self.count, self.ctx = n, final, 0, None

    def setup(self, **kwargs):
        self.ctx = kwargs["context"]

    def update(self) -> Status:
        self.count += 1
        if self.count < self.n:
            self.ctx.command(200.0, 0.0, 10.0)
            return Status.RUNNING
        if isinstance(self.final, Exception):
            self.ctx.command(200.0, 0.0, 10.0)
            raise self.final
        self.ctx.command(150.0, 0.0, 0.0)  # even a terminal tick that leaves motion on
        return self.final


class FakeTree:
    def __init__(self, root):
        self.root = root
        self.installs = 1
        self.routes = [["A", "D"]]
        self.context = None


@pytest.fixture
def mission(lab):
    py_trees.blackboard.Blackboard.clear()
    return lab


def run(mission, final, n=5, base_kw=None):
    clock = VirtualClock()
    base = FakeBase(clock, **(base_kw or {}))
    ctx = RobotContext(base=base, camera=FakeCamera(clock), clock=clock, operator=Operator())
    trace = io.StringIO()
    ex = Executive(mission, FakeTree(Scripted(n, final)), ctx, trace=trace)
    summary = ex.run()
    records = [json.loads(line) for line in trace.getvalue().splitlines()]
    return summary, base, records, clock


@pytest.mark.parametrize("final", [Status.SUCCESS, Status.FAILURE])
def test_terminal_status_sends_zero_in_the_same_tick(mission, final):
    summary, base, records, clock = run(mission, final)
    assert summary.status == final.name
    last_t = records[-1]["t"]
    assert base.commands[-1][1:] == (0.0, 0.0, 0.0)
    # the zero comes at the time of the final tick, not later
    assert base.commands[-1][0] == pytest.approx(last_t)
    assert records[-1]["setpoint"] == [0.0, 0.0, 0.0]
    assert summary.ticks == 5 == len(records)


def test_exception_in_a_behaviour_stops_and_fails_cleanly(mission):
    summary, base, records, clock = run(mission, RuntimeError("wheel fell off"), n=3)
    assert summary.status == "FAILURE"
    assert "wheel fell off" in summary.reason
    assert base.commands[-1][1:] == (0.0, 0.0, 0.0)
    assert "RuntimeError" in records[-1]["error"] and "Traceback" in records[-1]["error"]
    assert records[-1]["status"] == "FAILURE"


def test_hardware_error_reading_sensors_fails_with_its_message(mission):
    clock = VirtualClock()
    base = FakeBase(clock, fail_read=BaseError("I/O board not responding on /dev/pts/9 for 500 ms"))
    ctx = RobotContext(base=base, camera=FakeCamera(clock), clock=clock)
    ex = Executive(mission, FakeTree(Scripted(5, Status.SUCCESS)), ctx)
    summary = ex.run()
    assert summary.status == "FAILURE"
    assert summary.reason.startswith("I/O board not responding")
    assert base.commands[-1][1:] == (0.0, 0.0, 0.0)


def test_timeout_ends_the_mission():
    mission = load_mission(LAB, ["executive.tick_hz=10", "executive.max_time_s=1"])
    summary, base, records, clock = run(mission, Status.SUCCESS, n=10_000)
    assert summary.status == "FAILURE" and summary.reason == "timeout"
    assert 1.0 < summary.time_s <= 1.2
    assert base.commands[-1][1:] == (0.0, 0.0, 0.0)


def test_ticks_at_the_mission_rate(mission):
    summary, base, records, clock = run(mission, Status.SUCCESS, n=21)
    times = [r["t"] for r in records]
    assert times[1] - times[0] == pytest.approx(0.05)
    assert summary.time_s == pytest.approx(1.0)


def test_point_line_distance():
    assert point_line_distance((500, 30), (0, 0), (1000, 0)) == pytest.approx(30)
    assert point_line_distance((-4, 700), (0, 0), (0, 1000)) == pytest.approx(4)
