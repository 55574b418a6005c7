"""Shared fixtures."""

from __future__ import annotations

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
