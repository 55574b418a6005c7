"""Is a background link still alive? The check every base with an exchange thread makes
before it hands out its newest reading."""

from __future__ import annotations

import threading

from gridbt.errors import BaseError


def stale_reading(link: str, age_s: float, max_age_s: float,
                  thread: threading.Thread | None, closed: bool,
                  what: str = "exchange") -> BaseError | None:
    """The error to latch when the newest reading is older than `max_age_s` (the `what`
    stalled) or the thread that makes readings is gone; None while all is well."""
    if age_s > max_age_s:
        return BaseError(f"{link}: newest reading is {age_s * 1000:.0f} ms old (at most "
                         f"{max_age_s * 1000:.0f} ms): the {what} has stalled")
    if thread is not None and not thread.is_alive() and not closed:
        return BaseError(f"{link}: the {what} thread stopped")
    return None
