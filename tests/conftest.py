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
