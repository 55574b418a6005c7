"""Shared fixtures."""

from __future__ import annotations

import ipaddress
import socket
import threading
import time
from collections.abc import Iterator

import pytest


@pytest.fixture
def no_leaked_threads() -> Iterator[None]:
    """Fail a test that leaves threads (serial exchange, HTTP server, grabber) running."""
    before = set(threading.enumerate())
    yield
    end = time.monotonic() + 3.0
    while time.monotonic() < end and not set(threading.enumerate()) <= before:
        time.sleep(0.02)
    assert set(threading.enumerate()) <= before, "threads leaked"


@pytest.fixture(scope="session")
def dg_cli_run(tmp_path_factory):
    """`gridbt run missions/lab_obstacle_dg.yaml --mcap … --trace … --json`, run once.

    Returns (summary, records, mcap path, trace path); the replay and recording tests share it.
    """
    import contextlib
    import io
    import json

    import py_trees

    from gridbt import cli

    py_trees.blackboard.Blackboard.clear()
    d = tmp_path_factory.mktemp("dg_run")
    mcap, trace = d / "run.mcap", d / "run.jsonl"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = cli.main(["run", "missions/lab_obstacle_dg.yaml", "--mcap", str(mcap),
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
