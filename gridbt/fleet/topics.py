"""VDA 5050 topics and headers: `{interface}/v{major}/{manufacturer}/{serial}/{topic}`,
`headerId` per topic (+1 each message), ISO 8601 UTC timestamps, the broker address."""

from __future__ import annotations

import datetime as dt
import itertools
import threading
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlsplit

from gridbt.errors import InputError

#: published by the vehicle / subscribed by it
PUBLISHED = ("state", "visualization", "connection", "factsheet")
SUBSCRIBED = ("order", "instantActions")


def parse_broker(url: str) -> tuple[str, int]:
    """`mqtt://HOST:PORT` (or `HOST:PORT`) -> (host, port); port 1883 when not given."""
    text = url if "://" in url else f"mqtt://{url}"
    try:
        parts = urlsplit(text)
        port = parts.port or 1883
    except ValueError as exc:
        raise InputError(f"--broker: {url!r} is not mqtt://HOST:PORT ({exc})") from None
    if parts.scheme != "mqtt" or not parts.hostname:
        raise InputError(f"--broker: {url!r} is not mqtt://HOST:PORT")
    return parts.hostname, port


def timestamp() -> str:
    """Now as ISO 8601 UTC with milliseconds, e.g. 2026-12-21T18:30:01.123Z."""
    now = dt.datetime.now(dt.UTC)
    return now.strftime("%Y-%m-%dT%H:%M:%S.") + f"{now.microsecond // 1000:03d}Z"


@dataclass
class Identity:
    """Who the vehicle is on the broker and which protocol it speaks."""

    manufacturer: str
    serial_number: str
    version: str                    # 2.0, 2.1 or 3.0
    interface_name: str
    _counters: dict[str, itertools.count] = field(default_factory=dict, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    @property
    def major(self) -> int:
        return int(self.version.split(".")[0])

    @property
    def full_version(self) -> str:
        """[Major].[Minor].[Patch] as the header's `version` wants it."""
        return f"{self.version}.0"

    def topic(self, name: str) -> str:
        return (f"{self.interface_name}/v{self.major}/{self.manufacturer}/"
                f"{self.serial_number}/{name}")

    def header(self, topic: str) -> dict[str, Any]:
        """The header of the next message on `topic` (headerId counts per topic from 0)."""
        with self._lock:
            n = next(self._counters.setdefault(topic, itertools.count()))
        return {"headerId": n, "timestamp": timestamp(), "version": self.full_version,
                "manufacturer": self.manufacturer, "serialNumber": self.serial_number}
