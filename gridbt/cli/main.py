"""The command line: parse, call, print, exit code (0 ok, 1 mission failed, 2 bad input)."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from typing import Any

from gridbt import __version__
from gridbt.cli import (
    cmd_calib,
    cmd_ctl,
    cmd_dot,
    cmd_grid,
    cmd_hw,
    cmd_plan,
    cmd_replay,
    cmd_run,
    cmd_vision,
)
from gridbt.cli.common import (
    EXIT_FAILED,
    EXIT_INPUT,
    Parser,
    emit_json,
    emitted,
    one_line,
    reset_emitted,
)
from gridbt.errors import GridbtError, InputError

#: Each entry adds one sub-command to the parser.

COMMANDS: list[Callable[[Any], None]] = [
    cmd_plan.add_plan, cmd_run.add_run, cmd_ctl.add_ctl, cmd_replay.add_replay, cmd_dot.add_dot,
    cmd_hw.add_hw, cmd_calib.add_calib, cmd_vision.add_vision, cmd_grid.add_grid]


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="gridbt", description=__doc__)
    parser.add_argument("--version", action="version", version=f"gridbt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point: every gridbt error becomes one line on stderr and an exit code.

    With --json the error is also printed as one object `{"error": "..."}` on stdout
    (unless the command already printed its object).
    """
    reset_emitted()
    whole_process = argv is None  # the console script: the process ends when main returns
    argv = sys.argv[1:] if argv is None else list(argv)
    wants_json = "--json" in argv

    def fail(message: str, code: int) -> int:
        message = one_line(message)
        print(f"gridbt: error: {message}", file=sys.stderr)
        if wants_json and not emitted():
            emit_json({"error": message})
        return code

    try:
        args = build_parser().parse_args(argv)
        args.whole_process = whole_process
        return int(args.func(args))
    except InputError as exc:
        return fail(str(exc), EXIT_INPUT)
    except GridbtError as exc:
        return fail(str(exc), EXIT_FAILED)
    except KeyboardInterrupt:
        return fail("interrupted", EXIT_FAILED)
    except BrokenPipeError:
        return EXIT_FAILED
    except Exception as exc:  # noqa: BLE001 - a bug must still end in one clear line
        if os.environ.get("GRIDBT_DEBUG"):
            raise
        return fail(f"internal error: {type(exc).__name__}: {exc} "
                    "(set GRIDBT_DEBUG=1 for the traceback)", EXIT_FAILED)
