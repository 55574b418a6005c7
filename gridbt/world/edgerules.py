"""Edge rules of a grid file: speed limits, penalties, classes, closed edges.

A rule is a mapping of the keys in RULE_KEYS. It goes in an edge's options in the
`edges:` form (`[D, G, 1, {both: true, speed_limit_mm_s: 100}]`), in `edge_rules:` in the
`layout:` form (`{edge: [D, G], both: true, speed_limit_mm_s: 100}`), or in
`edge_classes:` for every edge of a class (`door: {speed_limit_mm_s: 100}`); an edge's own
keys win over its class's. `EdgeRules` holds them as arrays over a grid's edges.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gridbt.config.schema import describe, unknown_key
from gridbt.errors import ConfigError

#: What each rule key means (the grid-file documentation and error messages use this).
RULE_KEYS: dict[str, str] = {
    "speed_limit_mm_s": "the robot drives this edge at most this fast, mm/s",
    "speed_limit_pct": "…or at most this percentage of control.speed_mm_s (Nav2's speed_limit)",
    "penalty": "added to the edge's weight by every planner (fastest: seconds)",
    "class": "the edge's class: costs per class come from the mission (class_costs)",
    "closed": "true: the edge is never planned (until the file says otherwise)",
}


def parse_rule(opts: Mapping[str, Any], key: str) -> dict[str, Any]:
    """The rule keys of `opts`, checked (other keys are the caller's to check)."""
    out: dict[str, Any] = {}
    for k in RULE_KEYS:
        if k not in opts:
            continue
        v, sub = opts[k], f"{key}.{k}"
        if k == "class":
            if not isinstance(v, str) or not v:
                raise ConfigError(sub, f"expected a class name, got {describe(v)}")
        elif k == "closed":
            if not isinstance(v, bool):
                raise ConfigError(sub, f"expected true or false, got {describe(v)}")
        else:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(sub, f"expected a number, got {describe(v)}")
            v = float(v)
            if k == "penalty" and v < 0:
                raise ConfigError(sub, f"must be at least 0 (got {v:g})")
            if k == "speed_limit_mm_s" and v <= 0:
                raise ConfigError(sub, f"must be greater than 0 (got {v:g})")
            if k == "speed_limit_pct" and not 0 < v <= 100:
                raise ConfigError(sub, f"must be more than 0 and at most 100 (got {v:g})")
        out[k] = v
    return out


def parse_classes(data: Any, key: str = "edge_classes") -> dict[str, dict[str, Any]]:
    """`edge_classes: {door: {speed_limit_mm_s: 100, penalty: 2}}`, checked."""
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(key, f"expected a mapping of class: rules, got {describe(data)}")
    out: dict[str, dict[str, Any]] = {}
    for name, rules in data.items():
        sub = f"{key}.{name}"
        if not isinstance(name, str) or not name:
            raise ConfigError(sub, "class names must be text")
        if not isinstance(rules, dict):
            raise ConfigError(sub, f"expected a mapping of rules, got {describe(rules)}")
        for k in rules:
            if k not in RULE_KEYS or k == "class":
                raise unknown_key(f"{sub}.{k}", k, [r for r in RULE_KEYS if r != "class"],
                                  "docs/grids.md")
        out[name] = parse_rule(rules, sub)
    return out


@dataclass(frozen=True)
class EdgeRule:
    """The rules of one edge (None / False where it has none)."""

    speed_limit_mm_s: float | None = None
    speed_limit_pct: float | None = None
    penalty: float = 0.0
    edge_class: str | None = None
    closed: bool = False

    def as_options(self) -> dict[str, Any]:
        """The grid-file keys that say this rule (only those that are set)."""
        out: dict[str, Any] = {}
        if self.speed_limit_mm_s is not None:
            out["speed_limit_mm_s"] = self.speed_limit_mm_s
        if self.speed_limit_pct is not None:
            out["speed_limit_pct"] = self.speed_limit_pct
        if self.penalty:
            out["penalty"] = self.penalty
        if self.edge_class is not None:
            out["class"] = self.edge_class
        if self.closed:
            out["closed"] = True
        return out


class EdgeRules:
    """Rules as arrays over a grid's edges (inf / NaN / None / False where an edge has none)."""

    def __init__(self, n: int) -> None:
        self.speed_limit_mm_s = np.full(n, np.inf)
        self.speed_limit_pct = np.full(n, np.nan)
        self.penalty = np.zeros(n)
        self.edge_class: list[str | None] = [None] * n
        self.closed = np.zeros(n, dtype=bool)

    def __len__(self) -> int:
        return len(self.penalty)

    @classmethod
    def from_rules(cls, n: int, rules: Mapping[int, Mapping[str, Any]],
                   classes: Mapping[str, Mapping[str, Any]] | None = None) -> EdgeRules | None:
        """Arrays for `n` edges from the parsed rules of some of them (edge id: rule; class
        rules under the edge's own); None when no edge has a rule."""
        classes = classes or {}
        if not any(rules.values()):
            return None
        out = cls(n)
        for e, own in rules.items():
            out.give(e, {**classes.get(own.get("class", ""), {}), **own})
        return out

    def give(self, e: int, rule: Mapping[str, Any]) -> None:
        """Give edge `e` the rule keys in `rule`."""
        if "speed_limit_mm_s" in rule:
            self.speed_limit_mm_s[e] = rule["speed_limit_mm_s"]
        if "speed_limit_pct" in rule:
            self.speed_limit_pct[e] = rule["speed_limit_pct"]
        if "penalty" in rule:
            self.penalty[e] = rule["penalty"]
        if "class" in rule:
            self.edge_class[e] = rule["class"]
        if "closed" in rule:
            self.closed[e] = rule["closed"]

    def take(self, keep: np.ndarray) -> EdgeRules:
        """The rules of the edges `keep` (a boolean mask or edge ids), in that order."""
        ids = np.flatnonzero(keep) if keep.dtype == bool else keep
        out = EdgeRules(len(ids))
        out.speed_limit_mm_s = self.speed_limit_mm_s[ids]
        out.speed_limit_pct = self.speed_limit_pct[ids]
        out.penalty = self.penalty[ids]
        out.edge_class = [self.edge_class[i] for i in ids.tolist()]
        out.closed = self.closed[ids]
        return out

    def copy(self) -> EdgeRules:
        """An independent copy."""
        return self.take(np.arange(len(self)))

    def rule(self, e: int) -> EdgeRule:
        """The rule of edge `e`."""
        lim, pct = float(self.speed_limit_mm_s[e]), float(self.speed_limit_pct[e])
        return EdgeRule(None if math.isinf(lim) else lim, None if math.isnan(pct) else pct,
                        float(self.penalty[e]), self.edge_class[e], bool(self.closed[e]))

    def classes(self) -> set[str]:
        """The classes some edge has."""
        return {c for c in self.edge_class if c is not None}

    def class_cost(self, costs: Mapping[str, float]) -> np.ndarray:
        """Per edge: the mission's cost for its class (0 when it has none)."""
        return np.array([costs.get(c, 0.0) if c is not None else 0.0 for c in self.edge_class])

    def speed_mm_s(self, cruise_mm_s: float) -> np.ndarray:
        """Per edge: the speed it is driven at, the cruise speed capped by its limits."""
        pct = np.where(np.isnan(self.speed_limit_pct), 100.0, self.speed_limit_pct)
        result: np.ndarray = np.minimum(
            np.minimum(self.speed_limit_mm_s, pct / 100.0 * cruise_mm_s), cruise_mm_s)
        return result
