"""Typed config sections: load plain YAML data into dataclasses with one-line errors.

Each module that owns a mission section declares it as a dataclass with defaults; field
metadata may carry bounds (`gt`, `ge`, `le`, `lt`) and a `doc` string. `load(cls, data)`
checks types, bounds and unknown keys and raises ConfigError with the key path.
"""

from __future__ import annotations

import dataclasses
import reprlib
import types
import typing
from typing import Any, Literal, TypeVar, cast, get_args, get_origin, get_type_hints

from gridbt.errors import ConfigError

T = TypeVar("T")

_NONE = type(None)


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 3, 6, 6, 4
_REPR.maxstring, _REPR.maxlong, _REPR.maxother = 50, 30, 50


def describe(value: Any) -> str:
    """A short, quoted rendering of a value for error messages (bounded in time and length
    whatever the value: a huge or deeply nested one is cut before it is rendered)."""
    text = _REPR.repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


#: How long the list of known keys in an unknown-key message may be, characters: a longer
#: list is given closest first and ends with how many more (so that a cut never hides the
#: key meant, and the line stays within the CLI's one-line bound).
KNOWN_KEYS_BUDGET = 160


def _plain(name: str) -> str:
    """A key as typed carelessly: case, `-` and spaces do not matter (`Speed-MM-s`)."""
    return name.lower().replace("-", "_").replace(" ", "_")


def closest_key(given: str, known: typing.Sequence[str]) -> str | None:
    """The known key `given` is most likely a misspelling of (difflib's ratio on the plain
    forms, at least 0.7: `nodes` is not taken for `order`), or None when nothing is close."""
    import difflib

    plain = {_plain(k): k for k in known}
    hits = difflib.get_close_matches(_plain(given), list(plain), n=1, cutoff=0.7)
    return plain[hits[0]] if hits else None


def unknown_key(key: str, given: Any, known: typing.Sequence[str],
                listed_in: str = "docs/mission-reference.md") -> ConfigError:
    """The error for a key that is not one of `known`: `control.sped_mm_s: unknown key; did
    you mean speed_mm_s? (known: …)`. The list is whole when it is short (or no longer than
    its cut form); a long one (control has 48 keys) is given closest first, as much as fits,
    with how many more and where all of them are listed."""
    import difflib

    near = closest_key(str(given), known)
    hint = f"; did you mean {near}?" if near else ""
    whole = f"known: {', '.join(known)}"
    target = _plain(str(given))
    ranked = sorted(known, key=lambda k: -difflib.SequenceMatcher(None, target,
                                                                   _plain(k)).ratio())
    shown: list[str] = []
    for k in ranked:
        if len(", ".join([*shown, k])) > KNOWN_KEYS_BUDGET:
            break
        shown.append(k)
    cut = (f"known, closest first: {', '.join(shown)} and {len(known) - len(shown)} more; "
           f"{listed_in} lists them all")
    listed = whole if len(shown) == len(known) or len(whole) <= len(cut) else cut
    return ConfigError(key, f"unknown key{hint} ({listed})")


def kind_of(value: Any) -> str:
    """What a value is, without showing it: `a mapping`, `a list`, `text`, `a number`."""
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list | tuple):
        return "a list"
    if isinstance(value, bool):
        return "true/false"
    if isinstance(value, int | float):
        return "a number"
    return "text" if isinstance(value, str) else type(value).__name__


def secret_message(expected: str, value: Any) -> str:
    """The message for a field next to a secret (`doc(..., secret="...")`): what kind of
    value was expected and what kind came, never the value (it may be the password)."""
    return f"expected {expected}, got {kind_of(value)} (not shown: it may hold a secret)"


def _check_bounds(value: float, meta: typing.Mapping[str, Any], key: str) -> None:
    for name, ok, word in (
        ("gt", lambda v, b: v > b, "greater than"),
        ("ge", lambda v, b: v >= b, "at least"),
        ("lt", lambda v, b: v < b, "less than"),
        ("le", lambda v, b: v <= b, "at most"),
    ):
        if name in meta and not ok(value, meta[name]):
            raise ConfigError(key, f"must be {word} {meta[name]} (got {describe(value)})")


def convert(tp: Any, value: Any, key: str) -> Any:
    """Convert `value` to type `tp`, or raise ConfigError naming `key`."""
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        args = get_args(tp)
        if value is None and _NONE in args:
            return None
        tagged = _tagged(args)
        if tagged:
            return _convert_tagged(tagged, value, key)
        errors = []
        mapped = []   # errors of the dataclass choices, for a mapping value
        for arg in args:
            if arg is _NONE:
                continue
            try:
                return convert(arg, value, key)
            except ConfigError as exc:
                errors.append(exc)
                if dataclasses.is_dataclass(arg):
                    mapped.append(exc)
        if isinstance(value, dict) and len(mapped) == 1:
            raise mapped[0]  # a mapping meant the one mapping choice: name its own key
        raise errors[0] if len(errors) == 1 else ConfigError(
            key, f"{describe(value)} is not valid here ({'; '.join(e.message for e in errors)})"
        )
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            raise ConfigError(
                key, f"{describe(value)} is not one of {', '.join(map(str, choices))}"
            )
        return value
    if origin in (list, tuple):
        if not isinstance(value, list | tuple):
            raise ConfigError(key, f"expected a list, got {describe(value)}")
        args = get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(key, f"expected {len(args)} values, got {len(value)}")
            return tuple(convert(a, v, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
        item = args[0] if args else Any
        out = [convert(item, v, f"{key}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(key, f"expected a mapping, got {describe(value)}")
        kt, vt = get_args(tp) or (Any, Any)
        return {convert(kt, k, key): convert(vt, v, f"{key}.{k}") for k, v in value.items()}
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return load(tp, value, key)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(key, f"expected true or false, got {describe(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(key, f"expected a whole number, got {describe(value)}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(key, f"expected a number, got {describe(value)}")
        if value != value or value in (float("inf"), float("-inf")):
            raise ConfigError(key, f"expected a finite number, got {describe(value)}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(key, f"expected text, got {describe(value)}")
        return value
    if isinstance(tp, type):
        if isinstance(value, tp):
            return value
        raise ConfigError(key, f"expected {tp.__name__}, got {describe(value)}")
    return value


def _tagged(args: tuple[Any, ...]) -> dict[str, type] | None:
    """A union of dataclasses told apart by a `driver` literal: {driver value: class}."""
    classes = [a for a in args if a is not _NONE]
    if len(classes) < 2 or not all(dataclasses.is_dataclass(a) for a in classes):
        return None
    out: dict[str, type] = {}
    for cls in classes:
        tp = get_type_hints(cls).get("driver")
        if get_origin(tp) is not Literal:
            return None
        for choice in get_args(tp):
            out[str(choice)] = cls
    return out


def _convert_tagged(classes: dict[str, type], value: Any, key: str) -> Any:
    """Load the dataclass that `value['driver']` names."""
    if not isinstance(value, dict):
        raise ConfigError(key, f"expected a mapping with a driver, got {describe(value)}")
    sub = f"{key}.driver" if key else "driver"
    if "driver" not in value:
        raise ConfigError(sub, f"missing required key (one of {', '.join(classes)})")
    driver = value["driver"]
    if not isinstance(driver, str) or driver not in classes:
        raise ConfigError(sub, f"{describe(driver)} is not one of {', '.join(classes)}")
    return load(classes[driver], value, key)


def load(cls: type[T], data: Any, key: str = "") -> T:
    """Build dataclass `cls` from a mapping; unknown keys, wrong types and bounds are errors."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(key, f"expected a mapping, got {describe(data)}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cast(Any, cls)) if f.init}
    unknown = [k for k in data if k not in fields]
    if unknown:
        k = unknown[0]
        sub = f"{key}.{k}" if key else str(k)
        raise unknown_key(sub, k, list(fields))
    kwargs = {}
    for name, f in fields.items():
        sub = f"{key}.{name}" if key else name
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(sub, "missing required key")
            continue
        try:
            value = convert(hints[name], data[name], sub)
        except ConfigError:
            if "secret" not in f.metadata:
                raise
            raise ConfigError(sub, secret_message(f.metadata["secret"], data[name])) from None
        if isinstance(value, int | float) and not isinstance(value, bool):
            _check_bounds(value, f.metadata, sub)
        kwargs[name] = value
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        raise exc.under(key) if key else exc from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(key, str(exc)) from None


def set_dotted(data: dict, dotted: str, value: Any) -> None:
    """Apply `a.b.c = value` to nested mappings, creating intermediate mappings."""
    parts = dotted.split(".")
    if not all(parts):
        raise ConfigError(dotted, "empty part in dotted key")
    node = data
    for i, part in enumerate(parts[:-1]):
        nxt = node.get(part)
        if nxt is None:
            nxt = node[part] = {}
        if not isinstance(nxt, dict):
            raise ConfigError(".".join(parts[: i + 1]),
                              "is not a mapping, cannot set a key below it")
        node = nxt
    node[parts[-1]] = value


def doc(meta_doc: str, default: Any = dataclasses.MISSING, **bounds: Any) -> Any:
    """A dataclass field with a default, a doc string and bounds: `doc("cruise", 200.0, gt=0)`.
    `secret="what is expected"` marks a field where a secret may be typed by mistake (a
    user name, the name of a password's variable): its errors never show the value."""
    meta = {"doc": meta_doc, **bounds}
    if isinstance(default, list | dict | set):
        value = default
        return dataclasses.field(default_factory=lambda: type(value)(value), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)
