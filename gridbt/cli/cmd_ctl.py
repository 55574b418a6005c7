"""`gridbt ctl`: talk to a running mission over its control channel."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from gridbt.cli.common import EXIT_FAILED, EXIT_OK, emit_json


# ----- gridbt ctl -------------------------------------------------------------------------
def cmd_ctl(args: argparse.Namespace) -> int:
    """Pause, resume, quit or ask a running `gridbt run` through its control socket."""
    from gridbt.operator.channel import describe_status, request

    reply = request(args.socket, args.command)
    if args.json:
        emit_json(reply)
    elif not reply.get("ok"):
        print(f"gridbt: ctl: the run refused: {reply.get('error')}", file=sys.stderr)
    elif args.command == "status":
        print(describe_status(reply))
    else:
        print({"pause": "paused", "resume": "resumed", "quit": "quit asked for"}[args.command])
    return EXIT_OK if reply.get("ok") else EXIT_FAILED


def add_ctl(sub: Any) -> None:
    from gridbt.operator.channel import COMMANDS as CTL_COMMANDS

    p = sub.add_parser("ctl", help="pause, resume, quit or ask a running mission (its socket)")
    p.add_argument("socket", metavar="SOCKET", help="the path `gridbt run` printed at start")
    p.add_argument("command", choices=CTL_COMMANDS)
    p.add_argument("--json", action="store_true", help="print the answer as one JSON object")
    p.set_defaults(func=cmd_ctl)
