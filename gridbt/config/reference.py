"""The mission reference: every mission key with its type, default, bounds and doc string,
generated from the config dataclasses (`python -m gridbt.config.reference [-o FILE]`).

`docs/mission-reference.md` is this module's output; a test regenerates it and fails
when the file is stale, so a doc string edited without regenerating is caught.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import types
import typing
from collections.abc import Iterator
from typing import Any, Literal, get_args, get_origin, get_type_hints

from gridbt.bt import node_actions
from gridbt.config.yamlfile import MAX_DEPTH, MAX_FILE_BYTES, MAX_INT_DIGITS, MAX_VALUES
from gridbt.hw.sim.settings import Obstacle
from gridbt.mission.loading import CORE_KEYS, SECTIONS, StopEntry
from gridbt.mission.plugins import BUILTINS
from gridbt.world.gridfile import MAX_LAYOUT_NODES

HEADER = f"""# Mission reference

Every key of a mission file: its type, default, bounds and what it does. Generated from
the config dataclasses by `python -m gridbt.config.reference -o docs/mission-reference.md`; do
not edit by hand. Any key can be overridden on the command line with
`--set KEY=VALUE` (the value is read as YAML), e.g. `--set control.speed_mm_s=300`.
Unknown keys are errors.

Mission, grid and calibration files (and `--set` values) are plain YAML held to what a
config file needs, so that a malformed one is a one-line error at once: a regular file of
at most {MAX_FILE_BYTES} bytes (1 MiB), UTF-8; nesting at most {MAX_DEPTH} levels; anchors and
aliases expanding to at most {MAX_VALUES} values (an alias inside its own anchor is refused);
no explicit tags (`!!int`, `!!python/...`); no duplicate keys; whole numbers of at most
{MAX_INT_DIGITS} digits; a grid `layout:` of at most {MAX_LAYOUT_NODES} nodes (1000×1000).
"""

_BOUNDS = (("gt", ">"), ("ge", "≥"), ("lt", "<"), ("le", "≤"))


def type_name(tp: Any) -> str:
    """A reader's name for a field type: number, whole number, [number, number], a | b, …"""
    origin = get_origin(tp)
    if tp is float:
        return "number"
    if tp is int:
        return "whole number"
    if tp is bool:
        return "true/false"
    if tp is str:
        return "text"
    if tp is type(None):
        return "null"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(type_name(a) for a in get_args(tp))
    if origin is Literal:
        return " \\| ".join(str(a) for a in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if args and args[-1] is Ellipsis:
            return f"list of {type_name(args[0])}"
        return "[" + ", ".join(type_name(a) for a in args) + "]"
    if origin is list:
        (item,) = get_args(tp) or (Any,)
        return f"list of {type_name(item)}"
    if origin is dict:
        kt, vt = get_args(tp) or (Any, Any)
        return f"mapping of {type_name(kt)} to {type_name(vt)}"
    if tp is Any:
        return "any"
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return f"mapping ({variant_name(tp)})" if "driver" in tp.__dataclass_fields__ \
            else "mapping"
    return getattr(tp, "__name__", str(tp))


def default_text(f: dataclasses.Field) -> str:
    """The field's default as YAML would write it."""
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
    else:
        return "required"
    if dataclasses.is_dataclass(value):
        return "(below)"
    if isinstance(value, tuple):
        value = list(value)
    if isinstance(value, list) and value and dataclasses.is_dataclass(value[0]):
        return "(list)"
    return json.dumps(value)


def bounds_text(f: dataclasses.Field) -> str:
    """'> 0, ≤ 2000' from the field's metadata."""
    return ", ".join(f"{sign} {f.metadata[k]:g}" for k, sign in _BOUNDS if k in f.metadata)


def doc_text(f: dataclasses.Field, tp: Any) -> str:
    """The field's doc string, or the nested section's class doc."""
    text = f.metadata.get("doc", "")
    if not text and dataclasses.is_dataclass(tp) and isinstance(tp, type):
        text = (tp.__doc__ or "").strip().splitlines()[0]
    return str(text)


def rows(cls: type, prefix: str, note: str = "") -> Iterator[tuple[str, str, str, str, str]]:
    """(key, type, default, bounds, doc) of every key of `cls`, nested sections after.

    A field that is one of several sections (`hardware.base`: ea09, api1 or rest) lists the
    keys of each, their docs marked with the variant's `driver`."""
    hints = get_type_hints(cls)
    nested: list[tuple[str, type, str]] = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        tp = hints[f.name]
        key = f"{prefix}.{f.name}" if prefix else f.name
        item = _list_item(tp)
        value = _dict_item(tp)
        if item is not None:
            nested.append((f"{key}[]", item, ""))
        elif value is not None:
            nested.append((f"{key}.NODE[]", value, ""))
        elif dataclasses.is_dataclass(tp) and isinstance(tp, type):
            nested.append((key, tp, ""))
        else:
            nested += [(key, v, f"({variant_name(v)}) ") for v in variants(tp)]
        yield key, type_name(tp), default_text(f), bounds_text(f), note + doc_text(f, tp)
    for key, sub, sub_note in nested:
        yield from rows(sub, key, sub_note)


def variants(tp: Any) -> list[type]:
    """The sections a union field may hold (none when it is not a union of dataclasses)."""
    if get_origin(tp) not in (typing.Union, types.UnionType):
        return []
    return [a for a in get_args(tp) if dataclasses.is_dataclass(a) and isinstance(a, type)]


def variant_name(cls: type) -> str:
    """'driver: ea09' for a section told apart by its `driver` key, else the class name."""
    hint = get_type_hints(cls).get("driver")
    if get_origin(hint) is Literal and len(get_args(hint)) == 1:
        return f"driver: {get_args(hint)[0]}"
    return cls.__name__


def _list_item(tp: Any) -> type | None:
    """The dataclass a list field holds, if it holds one."""
    if get_origin(tp) in (list, tuple):
        args = get_args(tp)
        if args and dataclasses.is_dataclass(args[0]) and isinstance(args[0], type):
            return args[0]
    return None


def _dict_item(tp: Any) -> type | None:
    """The dataclass the lists of a mapping field hold (`at_nodes: {NODE: [...]}`)."""
    if get_origin(tp) is dict:
        args = get_args(tp)
        if len(args) == 2:
            return _list_item(args[1])
    return None


def _table(lines: list[str], body: list[tuple[str, ...]]) -> None:
    lines.append("| key | type | default | bounds | doc |")
    lines.append("|---|---|---|---|---|")
    for key, tp, default, bounds, doc in body:
        lines.append(f"| `{key}` | {tp} | {default} | {bounds} | {doc} |")
    lines.append("")


def reference() -> str:
    """The whole reference as Markdown."""
    lines = [HEADER, "## Top level", ""]
    _table(lines, [(k, tp, d, "", doc) for k, (tp, d, doc) in CORE_KEYS.items()])
    lines += ["## `obstacles:` (each item)", ""]
    _table(lines, list(rows(Obstacle, "obstacles[]")))
    lines += ["## `stops:` (each item)", "", (StopEntry.__doc__ or "").strip(), ""]
    _table(lines, list(rows(StopEntry, "stops[]")))
    for key, cls in SECTIONS.items():
        lines += [f"## `{key}:`", "", (cls.__doc__ or "").strip().splitlines()[0], ""]
        _table(lines, list(rows(cls, key)))
    for use, target in BUILTINS.items():
        action = getattr(node_actions, target.rpartition(":")[2])
        lines += [f"### `use: {use}`", "", " ".join((action.__doc__ or "").split()), ""]
        _table(lines, list(rows(action.Config, "args")))
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Write the mission reference (Markdown).")
    ap.add_argument("-o", "--output", help="file to write (default: stdout)")
    args = ap.parse_args(argv)
    text = reference()
    if args.output:
        with open(args.output, "w", encoding="utf-8") as fh:
            fh.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
