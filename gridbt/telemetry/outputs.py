"""Outputs a run writes besides its trace: what to say when one cannot be written."""

from __future__ import annotations

import sys


def warn_output(flag: str, path: str, why: str | BaseException, doing: str = "not written"
                ) -> None:
    """One warning line (stderr) about an output that could not be written: the run, its
    summary and its exit code go on as the mission made them (issue #29: an output after
    the mission never loses it)."""
    if isinstance(why, BaseException):
        why = getattr(why, "strerror", None) or str(why) or type(why).__name__
    text = " ".join(str(why).split())
    for prefix in (f"{flag} {path}: ", f"{path}: ", "cannot write: ", "FoxgloveError: "):
        text = text.removeprefix(prefix)
    text = text.removeprefix("[Errno 28] ")
    print(f"gridbt: warning: {flag} {path}: {doing}: {text[:300]}", file=sys.stderr,
          flush=True)
