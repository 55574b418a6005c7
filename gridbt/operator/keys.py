"""Operator keys from the terminal: space or `p` pauses and resumes, `q` quits.

`gridbt run` reads them whenever its standard input is a terminal, with the live display
or without it (`--json`, `--no-display`, output to a pipe).
"""

from __future__ import annotations

import os
import select
import sys
import threading
from typing import Any

from gridbt.bt.context import Operator

#: What the keys do, for messages.
KEYS_HELP = "space or p pause/resume, q quit"


class KeyReader:
    """Reads single keys from a terminal in a background thread and drives the Operator."""

    def __init__(self, operator: Operator, stream: Any = None) -> None:
        self.operator = operator
        self.stream = stream or sys.stdin
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._saved: list[Any] | None = None

    @property
    def available(self) -> bool:
        """Is the stream a terminal (so that keys can be read from it)?"""
        try:
            return bool(self.stream.isatty())
        except (AttributeError, ValueError, OSError):
            return False

    def start(self) -> None:
        if not self.available:
            return
        import termios
        import tty

        fd = self.stream.fileno()
        self._saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        self._thread = threading.Thread(target=self._loop, name="keys", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        fd = self.stream.fileno()
        while not self._stop.is_set():
            ready, _, _ = select.select([fd], [], [], 0.1)
            if ready:
                data = os.read(fd, 1)
                if not data:  # the terminal went away
                    return
                self.handle(data.decode(errors="ignore"))

    def handle(self, key: str) -> None:
        """Apply one key: space or p toggles pause, q quits."""
        if key in (" ", "p", "P"):
            self.operator.toggle()
        elif key in ("q", "Q"):
            self.operator.quit()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self._saved is not None:
            import termios

            try:
                termios.tcsetattr(self.stream.fileno(), termios.TCSADRAIN, self._saved)
            except (termios.error, OSError, ValueError):  # the terminal is gone (SIGHUP)
                pass
