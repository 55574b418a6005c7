"""What every sub-command shares: the parser, numbers, output paths, JSON, one-line errors."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
from collections.abc import Callable, Iterator
from typing import Any

from gridbt.errors import ConfigError, InputError

EXIT_OK, EXIT_FAILED, EXIT_INPUT = 0, 1, 2


class Parser(argparse.ArgumentParser):
    """argparse that reports usage errors as exit 2 with one line, like every other bad input."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sub = self.prog.removeprefix("gridbt").strip()
        raise InputError(f"{sub + ': ' if sub else ''}{message} (see {self.prog} --help)")


_emitted = [False]


def emit_json(obj: Any) -> None:
    """Print exactly one JSON object on stdout (and remember that one was printed)."""
    _emitted[0] = True
    print(json.dumps(obj, ensure_ascii=False))


def emitted() -> bool:
    """Whether this command already printed its JSON object."""
    return _emitted[0]


def reset_emitted() -> None:
    """A new command starts: no JSON object printed yet."""
    _emitted[0] = False


def number_arg(lo: float, hi: float, unit: str = "", integer: bool = False,
            lo_open: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite number within [lo, hi] (or (lo, hi] when lo_open)."""

    def parse(text: str) -> float:
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected {'a whole number' if integer else 'a number'}, got {text!r}") from None
        if not (math.isfinite(value) and (value > lo if lo_open else value >= lo)
                and value <= hi):
            span = (f"more than {lo:g} and at most {hi:g}" if lo_open
                    else f"from {lo:g} to {hi:g}")
            raise argparse.ArgumentTypeError(f"expected {span}{unit and ' ' + unit}, got {text}")
        return value

    parse.__name__ = "number"
    return parse


@contextlib.contextmanager
def about_mission(mission: Any) -> Iterator[None]:
    """Errors found while planning a loaded mission name its file (and key, when known)."""
    try:
        yield
    except ConfigError as exc:
        if not mission.source:
            raise
        raise exc.with_source(str(mission.source)) from None
    except InputError as exc:
        text = str(exc)
        if not mission.source or text.startswith("-"):  # about an option, not the file
            raise
        raise InputError(f"{mission.source}: {text}") from None


def check_output(flag: str, path: str, suffixes: tuple[str, ...],
                 devices: bool = False) -> None:
    """Refuse an output path whose folder is missing or whose type is not written; with
    `devices`, a writable character device (/dev/null, a terminal) is taken as it is."""
    import os.path
    import stat

    if devices:
        try:
            mode = os.stat(path).st_mode
        except OSError:
            mode = 0
        if stat.S_ISCHR(mode):
            if not os.access(path, os.W_OK):
                raise InputError(f"{flag} {path}: not writable")
            return
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise InputError(f"{flag} {path}: is a folder, expected a file name")
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise InputError(f"{flag} {path}: exists and is not writable")
    if not os.path.isdir(folder):
        raise InputError(f"{flag} {path}: folder {os.path.dirname(path) or '.'} does not exist")
    if not os.access(folder, os.W_OK):
        raise InputError(f"{flag} {path}: folder {os.path.dirname(path) or '.'} is not writable")
    suffix = path.rsplit(".", 1)[-1].lower() if "." in os.path.basename(path) else ""
    if suffix not in suffixes:
        what = f"cannot write .{suffix} files" if suffix else "no file type suffix"
        raise InputError(f"{flag} {path}: {what} (use {', '.join('.' + s for s in suffixes)})")


#: Longest error message printed (a value quoted in it is cut before this).
MAX_MESSAGE = 400


def one_line(message: str) -> str:
    """The message on one line of at most MAX_MESSAGE characters."""
    text = " ".join(message.split())
    return text if len(text) <= MAX_MESSAGE else text[:MAX_MESSAGE - 1] + "…"


def progress_printer(label: str, unit: str, stream: Any = None) -> Callable[[int, int], None]:
    """A `progress(done, total)` callback for slow writes (a GIF of a long run): on a
    terminal one line rewritten in place (`-o run.gif: 45/90 frames`) and wiped at the end;
    otherwise (a log, a pipe) a line at each quarter, so that a log shows it is moving."""
    import sys

    out = stream if stream is not None else sys.stderr
    tty = bool(getattr(out, "isatty", lambda: False)())
    shown = [0]

    def progress(done: int, total: int) -> None:
        text = f"{label}: {done}/{total} {unit}"
        if tty:
            end = done >= total
            out.write("\r" + (" " * len(text) + "\r" if end else text))
            out.flush()
        elif total > 0 and done < total and done * 4 // total > shown[0]:
            shown[0] = done * 4 // total
            print(text, file=out, flush=True)

    return progress
