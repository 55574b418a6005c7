"""The README and the guides in docs/ name only files the repository has.

A guide that says `gridbt hw check missions/lab_robotino.yaml` after that file was
replaced sends its reader to an error; every repository path the docs mention must
exist, except the files the reader is told to make."""

from __future__ import annotations

import re

import pytest

from tests.conftest import ROOT

#: paths the docs tell the reader to create (outputs of a command), not files of ours
MADE_BY_THE_READER = {"calib/mycam_160x120.yaml", "grids/x.yaml", "grids/graph.yaml"}

PATH = re.compile(r"(?<![\w/.-])((?:missions|docs|examples|bench|gridbt|tests|calib|grids)/"
                  r"[\w./-]*\.(?:yaml|py|md|png|json|js|css|html|geojson))")
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_path_a_doc_names_exists(doc):
    missing = []
    for path in sorted(set(PATH.findall(doc.read_text(encoding="utf-8")))):
        # grids/… in a mission file is relative to missions/
        if path in MADE_BY_THE_READER or (ROOT / path).exists() \
                or (ROOT / "missions" / path).exists():
            continue
        missing.append(path)
    assert missing == [], f"{doc.name} names files the repository does not have"


def test_the_check_sees_a_missing_file(tmp_path):
    text = "run `gridbt hw check missions/lab_robotino.yaml` and see docs/extending.md"
    assert PATH.findall(text) == ["missions/lab_robotino.yaml", "docs/extending.md"]
    assert not (ROOT / "missions" / "lab_robotino.yaml").exists()
