"""A file given where a mission was expected, told for what it is.

A new user's first mistake is often `gridbt run missions/grids/lab3x3.yaml`: the grid, not
the mission. Read as a mission it fails on `layout: unknown key`, which says nothing of
what to do; `grid_file_hint` says that it is a grid file, which missions beside it use
it, and the mission that would use it, in one line.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from gridbt.config.yamlfile import read_yaml
from gridbt.errors import ConfigError

#: Top-level keys of a grid file (either form); one of FORM_KEYS makes it a grid.
GRID_KEYS = ("name", "layout", "names", "weights", "edge_rules", "nodes", "edges",
             "edge_classes", "at_nodes")
FORM_KEYS = ("layout", "nodes")
#: How many mission files beside the grid are read to find one that uses it.
MAX_LOOKED_AT = 64


def grid_file_hint(data: Any, path: Path) -> ConfigError | None:
    """The error for a grid file given as a mission, or None when `data` is not one."""
    if not (isinstance(data, dict) and data and all(k in GRID_KEYS for k in data)
            and any(k in data for k in FORM_KEYS)):
        return None
    form = next(k for k in FORM_KEYS if k in data)
    first, last = _ends(data)
    users = missions_using(path)
    more = f" and {len(users) - 1} more" if len(users) > 1 else ""
    used = (f"missions that use it: {_shown(users[0])}{more} (gridbt run "
            f"{_shown(users[0])}); " if users else "")
    return ConfigError("", f"a grid file (it has `{form}`), not a mission; {used}a mission "
                       f"beside it would say {{grid: {path.name}, start: {{node: {first}, "
                       f"heading: N}}, goal: {{node: {last}}}}}", str(path))


def _ends(data: dict) -> tuple[str, str]:
    """The grid's first and last node (for the example), or placeholders when the grid
    itself does not load."""
    from gridbt.world.gridfile import grid_from_data

    try:
        names = list(grid_from_data(data).names)
    except Exception:  # noqa: BLE001 - a broken grid still gets the hint
        return "START", "GOAL"
    return names[0], names[-1]


def missions_using(grid: Path) -> list[Path]:
    """Mission files in the grid's folder and the one above whose `grid:` names this file
    (at most MAX_LOOKED_AT files read; unreadable ones are skipped)."""
    target = grid.resolve()
    folders = [target.parent, target.parent.parent]
    candidates = sorted({p for d in folders if d.is_dir() for ext in ("*.yaml", "*.yml")
                         for p in d.glob(ext) if p.resolve() != target})
    out = []
    for p in candidates[:MAX_LOOKED_AT]:
        try:
            data = read_yaml(p)
        except Exception:  # noqa: BLE001 - another file's problem is not this one's
            continue
        ref = data.get("grid") if isinstance(data, dict) else None
        if isinstance(ref, str) and (p.parent / ref).resolve() == target:
            out.append(p)
    return out


def _shown(path: Path) -> str:
    """A path as the user would type it from here: relative or absolute, the shorter."""
    rel = os.path.relpath(path)
    return rel if len(rel) <= len(str(path)) else str(path)


__all__ = ["grid_file_hint", "missions_using"]
