"""Behaviour plugins from the mission file: the `behaviours:` section and its loader.

    behaviours:
      guards:                          # inserted into the guarded selector
        - {use: mylab.guards:BatteryBelow, priority: after battery, args: {min_v: 23}}
      at_nodes:                        # run on arrival at a node, before the next motion
        H: [{use: wait, args: {seconds: 2}}, {use: mylab.actions:MarkVisit}]

`use:` is `module:Class` (the module is looked for next to the mission file first, then
on the Python path), a built-in name (`wait`, `snapshot`, `signal`) or a name registered
under the entry-point group `gridbt.bt`. The class must be a py_trees Behaviour
built as `Class(name=..., **args)`; when it has a `Config` dataclass attribute, `args` are
validated against it first (the same one-line errors as every other key) and every field
of it is passed. `name:` defaults to the class's `name_format` filled with the args (the
built-ins: "Wait 2 s"), else the class name. Everything is resolved, imported and built
once when the mission is loaded, so a bad entry is exit 2 before anything moves.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.metadata
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gridbt.config import schema
from gridbt.config.schema import doc
from gridbt.errors import ConfigError
from gridbt.world.grid import Grid

#: The built-in node actions, by the name `use:` gives them.
BUILTINS: dict[str, str] = {
    "wait": "gridbt.bt.node_actions:Wait",
    "snapshot": "gridbt.bt.node_actions:Snapshot",
    "signal": "gridbt.bt.node_actions:Signal",
}
#: Entry-point group under which packages register behaviours by name.
ENTRY_POINT_GROUP = "gridbt.bt"
#: The built-in guards a plugin guard is placed before or after (`priority:`).
GUARD_NAMES = ("robot", "collision", "battery", "quit", "pause", "obstacle")
_PRIORITY = re.compile(r"^\s*(?:(first|last)|(before|after)\s+(\w+))\s*$")


# ----- the section -----------------------------------------------------------------------
@dataclass(frozen=True)
class ActionEntry:
    """A behaviour to build from the mission file."""

    use: str = doc("module:Class, a built-in (wait, snapshot, signal) or a registered name")
    name: str | None = doc("its name in the tree, the trace and `dot` (default: from the class)",
                           None)
    args: dict[str, Any] = doc("keyword arguments for the class (checked against its Config)",
                               {})


@dataclass(frozen=True)
class GuardEntry(ActionEntry):
    """A guard: a condition that, when it returns SUCCESS, stops the mission safely."""

    priority: str = doc("where it goes among the guards: first, last, or before/after one of "
                        "collision, battery, quit, pause, obstacle", "after battery")
    reason: str | None = doc("the mission's end reason when it trips (default: the class name)",
                             None)

    def __post_init__(self) -> None:
        parse_priority(self.priority)


@dataclass(frozen=True)
class BehavioursConfig:
    """Mission section `behaviours:`: plugin guards and actions at nodes."""

    guards: list[GuardEntry] = doc("conditions inserted into the guarded selector", [])
    at_nodes: dict[str, list[ActionEntry]] = doc(
        "node name: actions run in order on arrival there, before the next motion", {})


def parse_priority(text: str) -> tuple[str, str | None]:
    """'after battery' -> ('after', 'battery'); 'first'/'last' -> (that, None)."""
    m = _PRIORITY.match(text) if isinstance(text, str) else None
    if m is None or (m.group(3) is not None and m.group(3) not in GUARD_NAMES):
        raise ConfigError("priority", f"{schema.describe(text)} is not a priority (first, last, "
                          f"or before/after one of {', '.join(GUARD_NAMES)})")
    if m.group(1):
        return m.group(1), None
    return m.group(2), m.group(3)


# ----- resolved ----------------------------------------------------------------------------
@dataclass(frozen=True)
class PluginSpec:
    """A checked entry: the class, its name and arguments; `build()` makes a fresh instance."""

    key: str
    use: str
    cls: type
    name: str
    kwargs: Mapping[str, Any]

    def build(self) -> Any:
        """A new behaviour (one per place it appears in a tree)."""
        return self.cls(name=self.name, **dict(self.kwargs))


@dataclass(frozen=True)
class GuardSpec(PluginSpec):
    """A checked guard entry."""

    placement: tuple[str, str | None] = ("after", "battery")
    reason: str = ""


@dataclass(frozen=True)
class Behaviours:
    """The mission's plugins, checked: guards in file order, actions by node."""

    guards: tuple[GuardSpec, ...] = ()
    at_nodes: Mapping[str, tuple[PluginSpec, ...]] = field(default_factory=dict)

    def actions_at(self, node: str) -> tuple[PluginSpec, ...]:
        """The actions to run on arrival at `node` (none when it has none)."""
        return tuple(self.at_nodes.get(node, ()))


# ----- loading -----------------------------------------------------------------------------
def resolve(config: BehavioursConfig, base_dir: Path, grid: Grid,
            key: str = "behaviours") -> Behaviours:
    """Import, check and trial-build every entry; ConfigError naming the key otherwise."""
    guards = []
    for i, g in enumerate(config.guards):
        k = f"{key}.guards[{i}]"
        spec = _spec(g, k, base_dir)
        guards.append(GuardSpec(spec.key, spec.use, spec.cls, spec.name, spec.kwargs,
                                parse_priority(g.priority), g.reason or spec.cls.__name__))
    at_nodes: dict[str, tuple[PluginSpec, ...]] = {}
    for node, entries in config.at_nodes.items():
        k = f"{key}.at_nodes.{node}"
        if node not in grid:
            raise ConfigError(k, f"{node!r} is not a node of grid {grid.name} "
                              f"(nodes: {grid.describe_nodes()})")
        at_nodes[node] = tuple(_spec(e, f"{k}[{j}]", base_dir) for j, e in enumerate(entries))
    return Behaviours(tuple(guards), at_nodes)


def resolve_actions(entries: list[ActionEntry], base_dir: Path,
                    key: str) -> tuple[PluginSpec, ...]:
    """Import, check and trial-build a list of actions (`key[0]`, `key[1]`, … in errors)."""
    return tuple(_spec(e, f"{key}[{j}]", base_dir) for j, e in enumerate(entries))


def _spec(entry: ActionEntry, key: str, base_dir: Path) -> PluginSpec:
    cls = load_class(entry.use, f"{key}.use", base_dir)
    kwargs = check_args(cls, entry.args, f"{key}.args")
    name = entry.name or default_name(cls, kwargs)
    spec = PluginSpec(key, entry.use, cls, name, kwargs)
    try:
        spec.build()
    except ConfigError as exc:
        raise exc.under(f"{key}.args") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{key}.args", f"{cls.__name__}(name=..., **args): {exc}") from None
    return spec


def default_name(cls: type, kwargs: Mapping[str, Any]) -> str:
    """The class's `name_format` filled with the args, else the class name."""
    fmt = getattr(cls, "name_format", None)
    if isinstance(fmt, str):
        try:
            return fmt.format(**kwargs)
        except (KeyError, IndexError, ValueError):
            pass
    return cls.__name__


def load_class(use: str, key: str, base_dir: Path) -> type:
    """The behaviour class `use` names (module docstring); ConfigError naming `key`."""
    import py_trees

    if ":" in use:
        target = use
    elif use in BUILTINS:
        target = BUILTINS[use]
    else:
        return _checked(_entry_point(use, key), use, key, py_trees.behaviour.Behaviour)
    module, _, attr = target.partition(":")
    if not module or not attr:
        raise ConfigError(key, f"{use!r} is not module:Class")
    mod = _import(module, key, base_dir)
    obj = mod
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ConfigError(key, f"module {module!r} has no class {attr!r}")
        obj = getattr(obj, part)
    return _checked(obj, use, key, py_trees.behaviour.Behaviour)


def _checked(obj: Any, use: str, key: str, base: type) -> type:
    if not (isinstance(obj, type) and issubclass(obj, base)):
        raise ConfigError(key, f"{use} is not a py_trees Behaviour class "
                          f"(got {type(obj).__name__} {getattr(obj, '__name__', obj)!r})")
    return obj


def _import(module: str, key: str, base_dir: Path) -> Any:
    """Import `module`, looking next to the mission file first."""
    here = str(base_dir.resolve())
    sys.path.insert(0, here)
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name is not None and (module == exc.name or module.startswith(exc.name + ".")):
            raise ConfigError(key, f"no module named {module!r} (looked in {here} and on the "
                              "Python path)") from None
        raise ConfigError(key, f"importing {module!r} failed: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - a broken plugin module is bad input, one line
        raise ConfigError(key, f"importing {module!r} failed: {type(exc).__name__}: "
                          f"{exc}") from None
    finally:
        try:
            sys.path.remove(here)
        except ValueError:
            pass


def _entry_point(name: str, key: str) -> Any:
    """The object registered as `name` in the entry-point group `gridbt.bt`."""
    found = importlib.metadata.entry_points(group=ENTRY_POINT_GROUP, name=name)
    ep = next(iter(found), None)
    if ep is None:
        known = sorted({*BUILTINS, *(e.name for e in
                                     importlib.metadata.entry_points(group=ENTRY_POINT_GROUP))})
        raise ConfigError(key, f"{name!r} is neither module:Class nor a registered behaviour "
                          f"(known: {', '.join(known)})")
    try:
        return ep.load()
    except Exception as exc:  # noqa: BLE001 - reported in one line
        raise ConfigError(key, f"{name!r} ({ep.value}) failed to load: {type(exc).__name__}: "
                          f"{exc}") from None


def check_args(cls: type, args: Mapping[str, Any], key: str) -> dict[str, Any]:
    """The keyword arguments for `cls`: checked against its `Config` dataclass if it has one
    (then every field of it, defaults included), else as given."""
    config = getattr(cls, "Config", None)
    if config is None or not (isinstance(config, type) and dataclasses.is_dataclass(config)):
        bad = [k for k in args if not isinstance(k, str) or not k.isidentifier()]
        if bad:
            raise ConfigError(f"{key}.{bad[0]}", "argument names must be identifiers")
        return dict(args)
    checked = schema.load(config, dict(args), key)
    return {f.name: getattr(checked, f.name) for f in dataclasses.fields(config) if f.init}
