"""Reading mission, grid and calibration files: YAML held to what a config file needs.

Every malformed input is a one-line ConfigError, found fast and in bounded memory:

- only a regular file (not a FIFO, a device, a directory; a symlink loop is an error) of
  at most `MAX_FILE_BYTES`, read as UTF-8;
- nesting at most `MAX_DEPTH` levels deep, aliases included;
- anchors and aliases are allowed, but what they expand to is counted before anything is
  built: at most `MAX_VALUES` values in all (a "billion laughs" file is refused before it
  expands), and an alias inside its own anchor (a recursive value) is refused;
- no explicit tags (`!!int x`, `!!python/...`): plain values only;
- no duplicate keys in a mapping;
- whole numbers of at most `MAX_INT_DIGITS` digits.

The events are checked first (libyaml's parser when it is installed), then the same text
is loaded by PyYAML's safe loader with the duplicate-key and number checks.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import Any

import yaml

from gridbt.errors import ConfigError

#: Largest mission, grid or calibration file read, bytes.
MAX_FILE_BYTES = 1 << 20
#: Deepest nesting of lists and mappings (a mission needs about 6).
MAX_DEPTH = 32
#: Most values (scalars, lists, mappings) a file may expand to, aliases included.
MAX_VALUES = 200_000
#: Longest whole number, in digits.
MAX_INT_DIGITS = 18

_Loader: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_INT = re.compile(r"[-+]?(0b[01_]+|0o?[0-7_]+|0x[0-9a-fA-F_]+|[0-9][0-9_]*(:[0-5]?[0-9])*)")


class Refused(Exception):
    """A YAML construct this reader does not take; `mark` says where."""

    def __init__(self, message: str, mark: Any = None) -> None:
        super().__init__(message)
        self.message = message
        self.mark = mark

    def text(self) -> str:
        where = ""
        if self.mark is not None:
            where = f"line {self.mark.line + 1}, column {self.mark.column + 1}: "
        return where + self.message


def _short_tag(tag: str) -> str:
    return tag.replace("tag:yaml.org,2002:", "!!")


def check_events(text: str) -> None:
    """Walk the YAML events once: depth, tags, and the size aliases expand to."""
    # one frame per open collection: [values so far, deepest level below, anchor]
    stack: list[list[Any]] = [[0, 0, None]]
    size: dict[str, tuple[int, int]] = {}  # anchor -> (values, depth) of its value
    open_anchors: set[str] = set()

    def add(values: int, depth: int, mark: Any) -> None:
        top = stack[-1]
        top[0] += values
        top[1] = max(top[1], depth)
        if len(stack) - 1 + depth > MAX_DEPTH:
            raise Refused(f"nested deeper than {MAX_DEPTH} levels", mark)
        if sum(f[0] for f in stack) > MAX_VALUES:
            raise Refused(f"expands to more than {MAX_VALUES} values (aliases included)", mark)

    for event in yaml.parse(text, Loader=_Loader):
        tag = getattr(event, "tag", None)
        if tag is not None and tag != "!" and not isinstance(event, yaml.DocumentStartEvent):
            raise Refused(f"explicit YAML tag {_short_tag(tag)} is not allowed (write the "
                          "value plainly)", event.start_mark)
        anchor = getattr(event, "anchor", None)
        if isinstance(event, yaml.AliasEvent):
            if event.anchor in open_anchors:
                raise Refused(f"alias *{event.anchor} inside its own anchor (a recursive "
                              "value)", event.start_mark)
            values, depth = size.get(event.anchor, (1, 0))
            add(values, depth, event.start_mark)
        elif isinstance(event, yaml.ScalarEvent):
            if anchor is not None:
                size[anchor] = (1, 0)
            add(1, 0, event.start_mark)
        elif isinstance(event, yaml.SequenceStartEvent | yaml.MappingStartEvent):
            if anchor is not None:
                open_anchors.add(anchor)
            stack.append([1, 0, anchor])
            if len(stack) - 1 > MAX_DEPTH:
                raise Refused(f"nested deeper than {MAX_DEPTH} levels", event.start_mark)
        elif isinstance(event, yaml.SequenceEndEvent | yaml.MappingEndEvent):
            values, depth, anchor = stack.pop()
            if anchor is not None:
                open_anchors.discard(anchor)
                size[anchor] = (values, depth + 1)
            add(values, depth + 1, event.start_mark)


class _StrictLoader(_Loader):
    """PyYAML's safe loader that refuses duplicate keys and over-long whole numbers."""

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, Any] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:
                    continue  # unhashable: PyYAML says so below
                if first is not None:
                    raise Refused(f"duplicate key {_describe_key(key)} (first at line "
                                  f"{first.line + 1})", key_node.start_mark)
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node: Any) -> int:
        digits = sum(c.isalnum() for c in str(node.value))
        if digits > MAX_INT_DIGITS:
            raise Refused(f"a whole number of {digits} digits is too large (at most "
                          f"{MAX_INT_DIGITS})", node.start_mark)
        value: int = super().construct_yaml_int(node)
        return value


_StrictLoader.add_constructor("tag:yaml.org,2002:int", _StrictLoader.construct_yaml_int)


def _describe_key(key: Any) -> str:
    text = repr(key)
    return text if len(text) <= 40 else text[:37] + "..."


def parse_yaml(text: str) -> Any:
    """Load YAML text under the rules of the module doc; raises Refused or yaml.YAMLError."""
    check_events(text)
    return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a safe loader


#: Keys whose `--set` value is never shown in a message (a secret may be typed there).
SECRET_KEYS = ("user", "password_env", "password")


def parse_value(text: str, key: str) -> Any:
    """One `--set KEY=VALUE` value, under the same rules as a file."""
    shown = "(not shown)" if key.rsplit(".", 1)[-1] in SECRET_KEYS else _describe_key(text)
    try:
        return parse_yaml(text)
    except Refused as exc:
        raise ConfigError(f"--set {key}", f"value {shown}: {exc.message}") from None
    except yaml.YAMLError:
        raise ConfigError(f"--set {key}", f"value {shown} is not valid YAML") from None


def read_bytes(path: str | Path, what: str = "a YAML file",
               max_bytes: int = MAX_FILE_BYTES) -> bytes:
    """The one gate every input file goes through (missions, grids, calibrations, traces,
    images): a regular file of at most `max_bytes`, read without blocking; anything else
    (a FIFO, /dev/zero, a directory, a name too long, a symlink loop) is a ConfigError
    (exit 2) naming the file, before a byte is read."""
    src = shown_path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ConfigError("", "file not found", src) from None
    except (OSError, RuntimeError, ValueError) as exc:  # a symlink loop, a name too long, ...
        raise ConfigError("", f"cannot read: {getattr(exc, 'strerror', None) or exc}",
                          src) from None
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError("", f"is a directory, expected {what}", src)
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError("", f"is not a regular file (a device, pipe or socket), expected "
                          f"{what}", src)
    if st.st_size > max_bytes:
        raise ConfigError("", f"is {st.st_size} bytes; files are read up to "
                          f"{max_bytes} bytes", src)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):  # swapped since the stat
                raise ConfigError("", f"is not a regular file, expected {what}", src)
            raw = f.read(max_bytes + 1)
    except OSError as exc:
        raise ConfigError("", f"cannot read: {exc.strerror or exc}", src) from None
    if len(raw) > max_bytes:
        raise ConfigError("", f"is more than {max_bytes} bytes; files are read up to "
                          f"{max_bytes} bytes", src)
    return raw


def shown_path(path: str | Path, longest: int = 160) -> str:
    """The path as a message shows it: a name too long for the filesystem is cut in the
    middle, so that the message still fits on its line and says why."""
    text = str(path)
    return text if len(text) <= longest else f"{text[:longest // 2]}…{text[-longest // 2:]}"


def is_file(path: Path, key: str, what: str = "a YAML file") -> bool:
    """Whether `path` names an existing file, for a key that names one (`calibration:`):
    False when nothing is there; a FIFO, a device or a directory, or a name the
    filesystem cannot take (too long, a symlink loop) is a ConfigError on `key`, never an
    OSError."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return False
    except (OSError, RuntimeError, ValueError) as exc:
        raise ConfigError(key, f"cannot read ({getattr(exc, 'strerror', None) or exc}): "
                          f"{shown_path(path)}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(key, f"{path}: is not a regular file (a device, pipe, socket or "
                          f"directory), expected {what}")
    return True


def read_text(path: Path, what: str = "a YAML file") -> str:
    """A regular file of at most MAX_FILE_BYTES as UTF-8 text (`read_bytes`)."""
    raw = read_bytes(path, what)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError("", f"is not UTF-8 text (byte {exc.start})", shown_path(path)) \
            from None


def read_yaml(path: Path) -> Any:
    """Load a YAML file; every malformed file is a one-line ConfigError naming it."""
    return parse_text(read_text(path), str(path))


def parse_text(text: str, source: str) -> Any:
    """Load YAML text read from `source`; every malformed text is a one-line ConfigError."""
    try:
        return parse_yaml(text)
    except Refused as exc:
        raise ConfigError("", exc.text(), source) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError("", f"YAML syntax error at {where}{problem}", source) from None
