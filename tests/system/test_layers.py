"""The layers point one way: a rule per package (LAYERS), no import cycle, adapters know
nothing above hw/, one composition root, and `gridbt plan` loads neither OpenCV nor py_trees.

The imports are read from the source (every `import` statement, also those inside
functions and under `if TYPE_CHECKING:`), so a lazy or type-only import counts too.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import LAB, ROOT

PACKAGE = ROOT / "gridbt"

#: The layers, bottom up, one rule per package: a module may import its own layer and those
#: below, never above (docs/architecture.md draws them). A subpackage or module named here
#: is placed by its own entry (the longest name wins):
#: - `gridbt.bt.guard_config` is the mission's `guards:` section, read by the loader;
#: - `gridbt.config.reference` writes the mission-key reference from every section, so it
#:   sits at the top with the command line.
LAYERS: list[tuple[int, tuple[str, ...]]] = [
    (0, ("gridbt", "gridbt.errors", "gridbt.config", "gridbt.bt.guard_config",
         "gridbt.fleet.settings")),
    (1, ("gridbt.world", "gridbt.perception", "gridbt.control", "gridbt.hw",
         "gridbt.hw.drivers")),
    (2, ("gridbt.planning", "gridbt.hw.sim", "gridbt.hw.emulators")),
    (3, ("gridbt.mission",)),
    (4, ("gridbt.bt",)),
    (5, ("gridbt.executive", "gridbt.telemetry", "gridbt.operator")),
    (6, ("gridbt.app", "gridbt.testing")),
    (7, ("gridbt.fleet",)),
    (8, ("gridbt.cli", "gridbt.__main__", "gridbt.config.reference")),
]
#: What a module in gridbt/hw/ may import from gridbt.
HW_MAY_IMPORT = ("gridbt.hw", "gridbt.errors", "gridbt.config.schema", "gridbt.world.grid",
                 "gridbt.world.markers", "gridbt.control.kinematics", "gridbt.perception.camera",
                 "gridbt.hw.sim.render")
#: The adapters: only the composition root (and the command line's `hw` commands) may
#: import one of them together with the mission.
ADAPTERS = ("gridbt.hw.sim.simulator", "gridbt.hw.factory", "gridbt.hw.drivers.ea09",
            "gridbt.hw.drivers.ea09_serial", "gridbt.hw.drivers.boardbase",
            "gridbt.hw.drivers.api1", "gridbt.hw.drivers.rest", "gridbt.hw.drivers.vapix",
            "gridbt.hw.emulators", "gridbt.hw.check")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def gridbt_imports(path: Path, modules: set[str]) -> set[str]:
    """The gridbt modules a source file imports, anywhere in it."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    me = module_name(path)
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = me.rsplit(".", node.level - (path.name == "__init__.py"))[0]
                target = f"{base}.{node.module}" if node.module else base
            else:
                target = node.module or ""
            names = [f"{target}.{a.name}" if f"{target}.{a.name}" in modules else target
                     for a in node.names]
        else:
            continue
        out.update(n for n in names if n.split(".")[0] == "gridbt" and n in modules)
    out.discard(me)
    return out


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    files = sorted(PACKAGE.rglob("*.py"))
    modules = {module_name(p) for p in files}
    return {module_name(p): gridbt_imports(p, modules) for p in files}


def layer(module: str) -> int:
    best: tuple[int, int] | None = None  # (prefix length, layer)
    for rank, prefixes in LAYERS:
        for prefix in prefixes:
            # the package itself is no prefix: each module must be placed
            if module == prefix or (prefix != "gridbt" and module.startswith(prefix + ".")):
                if best is None or len(prefix) > best[0]:
                    best = (len(prefix), rank)
    assert best is not None, f"{module} is in no layer: add it to LAYERS"
    return best[1]


def test_the_walk_sees_lazy_and_type_only_imports(graph):
    assert "gridbt.executive.record" in graph["gridbt.operator.display"]    # under TYPE_CHECKING
    assert "gridbt.hw.factory" in graph["gridbt.app.compose"]     # inside a function
    assert "gridbt.hw.drivers.ea09" in graph["gridbt.hw.check"]       # `from gridbt.hw import ea09`


def test_no_import_cycle(graph):
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                cycle = stack[stack.index(n):] + [n]
                pytest.fail("import cycle: " + " → ".join(cycle))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def upward(graph: dict[str, set[str]]) -> list[str]:
    """Every import of a module from a layer above its own."""
    return [f"{m} (layer {layer(m)}) imports {n} (layer {layer(n)})"
            for m, deps in sorted(graph.items()) for n in sorted(deps) if layer(n) > layer(m)]


def test_layers_point_one_way(graph):
    assert upward(graph) == []


def test_the_rules_catch_an_import_upwards():
    """The rule is not vacuous: the grid importing the tree, or a driver the executive, is
    reported; a subpackage's own entry overrides its parent's."""
    fake = {"gridbt.world.grid": {"gridbt.bt.tree"}, "gridbt.hw.drivers.rest":
            {"gridbt.executive.loop"}, "gridbt.mission.loading": {"gridbt.bt.guard_config"}}
    assert upward(fake) == [
        "gridbt.hw.drivers.rest (layer 1) imports gridbt.executive.loop (layer 5)",
        "gridbt.world.grid (layer 1) imports gridbt.bt.tree (layer 4)"]


def test_observers_know_only_the_tick_record(graph):
    """The display, the control channel and the recorders are tick observers: of the
    executive they import only its read-only `TickRecord`, never the loop or its state."""
    observers = ("gridbt.telemetry", "gridbt.operator")
    wrong = [f"{m} imports {n}" for m, deps in sorted(graph.items())
             if m.startswith(observers) for n in sorted(deps)
             if n.startswith("gridbt.executive") and n != "gridbt.executive.record"]
    assert wrong == []
    assert "gridbt.executive.record" in graph["gridbt.operator.channel"]
    record = graph["gridbt.executive.record"]          # the record itself depends on no
    assert not any(n.startswith("gridbt.executive") for n in record)  # part of the loop


def test_adapters_know_nothing_above_hw_interfaces(graph):
    wrong = [f"{m} imports {n}" for m, deps in sorted(graph.items())
             if m.startswith("gridbt.hw.") for n in sorted(deps)
             if not any(n == p or n.startswith(p + ".") for p in HW_MAY_IMPORT)]
    assert wrong == []


def test_one_composition_root_knows_mission_and_adapters(graph):
    both = sorted(m for m, deps in graph.items()
                  if "gridbt.mission.loading" in deps and deps & set(ADAPTERS))
    assert both == ["gridbt.app.compose", "gridbt.cli.cmd_hw"]
    builds = sorted(m for m, deps in graph.items() if "gridbt.hw.sim.simulator" in deps
                    and not m.startswith("gridbt.hw."))
    assert builds == ["gridbt.app.compose"]


def test_gridbt_plan_loads_neither_opencv_nor_py_trees_nor_the_simulator():
    code = ("import json, sys\n"
            "from gridbt.cli.main import main\n"
            f"code = main(['plan', {str(LAB)!r}, '--json'])\n"
            "heavy = sorted(m for m in sys.modules if m.split('.')[0] in ('cv2', 'py_trees')\n"
            "               or m in ('gridbt.hw.sim.simulator', 'gridbt.hw.sim.render',\n"
            "                        'gridbt.perception.detector',\n"
            "                        'matplotlib', 'rich'))\n"
            "print(json.dumps({'code': code, 'heavy': heavy}))\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd="/",
                       check=True)
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out == {"code": 0, "heavy": []}
