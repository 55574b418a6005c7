"""docs/mission-reference.md lists every mission key and is regenerated from the dataclasses."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import types
import typing
from pathlib import Path
from typing import get_origin

import pytest

from gridbt.bt import node_actions
from gridbt.config import reference
from gridbt.hw.sim.settings import Obstacle
from gridbt.mission.loading import CORE_KEYS, SECTIONS, StopEntry
from tests.conftest import ROOT

DOC = ROOT / "docs" / "mission-reference.md"


def keys_of(cls: type, prefix: str) -> set[str]:
    out = set()
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}.{f.name}"
        out.add(key)
        tp = hints[f.name]
        args = getattr(tp, "__args__", ())
        if dataclasses.is_dataclass(tp):
            out |= keys_of(tp, key)
        elif get_origin(tp) in (list, tuple) and args and dataclasses.is_dataclass(args[0]):
            out |= keys_of(args[0], key + "[]")
        elif len(args) == 2 and dataclasses.is_dataclass(getattr(args[1], "__args__", [0])[0]):
            out |= keys_of(args[1].__args__[0], key + ".NODE[]")
        else:  # one of several sections (hardware.base: ea09, api1 or rest)
            for variant in args:
                if dataclasses.is_dataclass(variant) and isinstance(variant, type):
                    out |= keys_of(variant, key)
    return out


def test_the_reference_is_up_to_date():
    assert DOC.read_text(encoding="utf-8") == reference.reference(), (
        "docs/mission-reference.md is stale: run "
        "`python -m gridbt.config.reference -o docs/mission-reference.md`")


def test_every_key_is_listed_with_a_doc_string():
    text = DOC.read_text(encoding="utf-8")
    expected = set(CORE_KEYS) | keys_of(Obstacle, "obstacles[]") | keys_of(StopEntry, "stops[]")
    for name, cls in SECTIONS.items():
        expected |= keys_of(cls, name)
    for action in (node_actions.Wait, node_actions.Snapshot, node_actions.Signal):
        expected |= keys_of(action.Config, "args")
    listed = {line.split("`")[1] for line in text.splitlines() if line.startswith("| `")}
    assert listed == expected
    undocumented = [line for line in text.splitlines()
                    if line.startswith("| `") and line.rstrip().endswith("|  |")]
    assert undocumented == []


def test_a_changed_doc_string_makes_the_reference_stale(monkeypatch):
    from gridbt.control.config import ControlConfig

    field = ControlConfig.__dataclass_fields__["speed_mm_s"]
    monkeypatch.setattr(field, "metadata",
                        types.MappingProxyType({**field.metadata, "doc": "a new doc string"}))
    assert "a new doc string" in reference.reference()
    assert DOC.read_text(encoding="utf-8") != reference.reference()


@pytest.mark.parametrize("args", [[], ["-o", "{tmp}/ref.md"]])
def test_the_generator_runs_as_a_module(tmp_path, args):
    args = [a.format(tmp=tmp_path) for a in args]
    p = subprocess.run([sys.executable, "-m", "gridbt.config.reference", *args],
                       capture_output=True, text=True, check=True, cwd=tmp_path)
    text = p.stdout if not args else (tmp_path / "ref.md").read_text(encoding="utf-8")
    assert text == reference.reference()


def test_docs_and_docstrings_stand_alone():
    """Nothing in the repository points at documents its users do not have."""
    needles = ("SPEC §", "SPEC.md", "DESIGN.md", "STYLE.md", "/work/shared", "(SPEC", "DESIGN \"")
    files = [ROOT / "README.md", *ROOT.glob("docs/**/*.md"), *ROOT.glob("gridbt/**/*.py"),
             *ROOT.glob("gridbt/**/*.yaml"), *ROOT.glob("tests/**/*.py"), *ROOT.glob("bench/*.py"),
             *ROOT.glob("missions/**/*.yaml"), *ROOT.glob("calib/*.yaml")]
    here = Path(__file__).resolve()
    hits = [f"{p.relative_to(ROOT)}: {n}" for p in files if p.resolve() != here
            for n in needles if n in p.read_text(encoding="utf-8")]
    assert hits == []
