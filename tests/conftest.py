"""Shared fixtures (on gridbt.testing, whose pytest plugin adds `robot`, `fake_base`, ...) and
the repository's paths (absolute: the tests run from any directory)."""

from __future__ import annotations

import ipaddress
import os
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import py_trees
import pytest

from gridbt.bt.context import SENSORS, NavState, RobotContext
from gridbt.mission.loading import Mission, load_mission
from gridbt.testing import (
    FakeBase,
    VirtualClock,
    blackboard_client,
    reset_blackboard,
    robot_context,
    sense,
)

#: The repository and what tests read from it.
ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"
LAB = MISSIONS / "lab_a_to_i.yaml"
CALIB = ROOT / "calib" / "axis207w_160x120.yaml"


#: The property and fuzz tests draw a fifth of their examples in the default suite and all
#: of them in the deep pass (`GRIDBT_DEEP=1`, which .ci/run runs after the slow tests).
DEEP = os.environ.get("GRIDBT_DEEP") == "1"


def examples(n: int) -> int:
    """How many examples a property test with `n` of them draws in this pass."""
    return n if DEEP else max(10, n // 5)


def wait_for(cond: Callable[[], bool], timeout: float = 2.0) -> bool:
    """Poll `cond` (a link, a thread, an emulator) until it holds or `timeout` passes."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.005)
    return cond()


def mission_path(name: str) -> str:
    """Absolute path of `missions/NAME.yaml` (or of a file below missions/)."""
    return str(MISSIONS / (name if name.endswith(".yaml") else f"{name}.yaml"))


@pytest.fixture
def lab() -> Mission:
    """The lab mission (A facing N to I on the lab grid)."""
    return load_mission(LAB)


@pytest.fixture
def no_leaked_threads() -> Iterator[None]:
    """Fail a test that leaves threads (serial exchange, HTTP server, grabber) running."""
    before = set(threading.enumerate())
    yield
    end = time.monotonic() + 3.0
    while time.monotonic() < end and not set(threading.enumerate()) <= before:
        time.sleep(0.02)
    assert set(threading.enumerate()) <= before, "threads leaked"


@dataclass
class Rig:
    """A behaviour's world without a tree (gridbt.testing): fakes, a RobotContext and the run's
    blackboard keys with a run's first values."""

    clock: VirtualClock
    base: FakeBase
    camera: Any
    ctx: RobotContext
    bb: py_trees.blackboard.Client

    def sense(self) -> None:
        """Put the base's reading and a camera frame on the blackboard."""
        sense(self.ctx)

    def setup(self, *behaviours: py_trees.behaviour.Behaviour) -> None:
        """Hand the context to behaviours (and their children)."""
        for b in behaviours:
            for node in b.iterate():
                node.setup(context=self.ctx)


@pytest.fixture
def rig_factory() -> Iterator[Callable[..., Rig]]:
    """make(base=None, camera=None, nav=NavState("A", 90), camera_model=None) -> Rig; the
    blackboard is cleared before and after."""

    def make(base: FakeBase | None = None, camera: Any = None, nav: NavState | None = None,
             camera_model: Any = None) -> Rig:
        ctx = robot_context(base, camera, camera_model=camera_model, nav=nav)
        assert isinstance(ctx.base, FakeBase) and isinstance(ctx.clock, VirtualClock)
        bb = blackboard_client("rig")
        bb.set(SENSORS, ctx.base.read())
        return Rig(ctx.clock, ctx.base, ctx.camera, ctx, bb)

    reset_blackboard()
    yield make
    reset_blackboard()


@pytest.fixture
def rig(rig_factory: Callable[..., Rig]) -> Rig:
    """A Rig with a FakeBase at A facing north and a blank camera."""
    return rig_factory()


@pytest.fixture(scope="session")
def dg_cli_run(tmp_path_factory):
    """`gridbt run missions/lab_obstacle_dg.yaml --mcap … --trace … --json`, run once.

    Returns (summary, records, mcap path, trace path); the replay and recording tests share it.
    """
    import contextlib
    import io
    import json

    from gridbt.cli import main as cli

    py_trees.blackboard.Blackboard.clear()
    d = tmp_path_factory.mktemp("dg_run")
    mcap, trace = d / "run.mcap", d / "run.jsonl"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = cli.main(["run", mission_path("lab_obstacle_dg"), "--mcap", str(mcap),
                       "--trace", str(trace), "--json"])
    assert rc == 0
    records = [json.loads(line) for line in trace.read_text().splitlines()]
    return json.loads(out.getvalue()), records, mcap, trace


_real_connect = socket.socket.connect
_real_connect_ex = socket.socket.connect_ex


def _check_loopback(address: object) -> None:
    """Refuse (before any packet) a TCP/UDP connection to anything but the loopback."""
    if isinstance(address, tuple) and address and isinstance(address[0], str):
        host = address[0]
        try:
            ok = ipaddress.ip_address(host.split("%", 1)[0]).is_loopback
        except ValueError:
            ok = host == "localhost"
        if not ok:
            raise AssertionError(f"a test tried to contact {host}: tests talk to 127.0.0.1 only")


def _guarded_connect(self: socket.socket, address: object) -> None:
    _check_loopback(address)
    return _real_connect(self, address)  # type: ignore[arg-type]


def _guarded_connect_ex(self: socket.socket, address: object) -> int:
    _check_loopback(address)
    return _real_connect_ex(self, address)  # type: ignore[arg-type]


@pytest.fixture(autouse=True, scope="session")
def loopback_only() -> Iterator[None]:
    """Every test in this process may only open connections to the loopback."""
    socket.socket.connect = _guarded_connect  # type: ignore[method-assign]
    socket.socket.connect_ex = _guarded_connect_ex  # type: ignore[method-assign]
    yield
    socket.socket.connect = _real_connect  # type: ignore[method-assign]
    socket.socket.connect_ex = _real_connect_ex  # type: ignore[method-assign]
