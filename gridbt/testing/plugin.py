"""gridbt's pytest plugin (registered as the `pytest11` entry point `gridbt`): fixtures for
testing behaviours with `gridbt.testing`.

- `virtual_clock`: a VirtualClock at t = 0.
- `fake_base`: a FakeBase on that clock (battery 24 V, nothing near, bumper open).
- `fake_camera`: a FakeCamera on that clock (blank frames).
- `robot`: a RobotContext on those fakes; the blackboard holds a fresh run's keys, and is
  cleared again after the test.
- `blackboard`: a client that reads and writes every key of the run.

    def test_my_action(robot, blackboard):
        action = MarkVisit(name="Mark visit", path="visits.jsonl")
        action.setup(context=robot)
        tick_until(action, lambda b: b.status == Status.SUCCESS, max_ticks=5)
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    import py_trees

    from gridbt.bt.context import RobotContext
    from gridbt.testing import FakeBase, FakeCamera, VirtualClock


@pytest.fixture
def virtual_clock() -> VirtualClock:
    """A VirtualClock at t = 0."""
    from gridbt.testing import VirtualClock

    return VirtualClock()


@pytest.fixture
def fake_base(virtual_clock: VirtualClock) -> FakeBase:
    """A FakeBase on the test's clock."""
    from gridbt.testing import FakeBase

    return FakeBase(virtual_clock)


@pytest.fixture
def fake_camera(virtual_clock: VirtualClock) -> FakeCamera:
    """A FakeCamera (blank frames) on the test's clock."""
    from gridbt.testing import FakeCamera

    return FakeCamera(virtual_clock)


@pytest.fixture
def robot(fake_base: FakeBase, fake_camera: FakeCamera,
          virtual_clock: VirtualClock) -> Iterator[RobotContext]:
    """A RobotContext on the fakes, with a fresh run's blackboard (cleared afterwards)."""
    from gridbt.testing import reset_blackboard, robot_context

    yield robot_context(fake_base, fake_camera, virtual_clock)
    reset_blackboard()


@pytest.fixture
def blackboard(robot: RobotContext) -> py_trees.blackboard.Client:
    """Read and write the run's blackboard keys (`gridbt.bt`: `NAV.read(blackboard)`)."""
    from gridbt.testing import blackboard_client

    return blackboard_client("test")
