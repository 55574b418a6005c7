"""BehaviorTree.CPP itself (behaviortreepy, BT.CPP 4.8) as the judge of gridbt's BT.CPP XML
and Groot2 log files.

What behaviortreepy 0.1.4 cannot do, and how the tests go round it:
- its `register_simple_*` take no ports, so BT.CPP's manifest of a Python leaf has none,
  and BT.CPP refuses a port attribute that is not in a node's `providedPorts()`. The
  tree elements' port attributes are therefore taken off before BT.CPP builds the tree
  (names, `_uid`s, structure and the TreeNodesModel stay as exported); the ports are
  checked against the TreeNodesModel here instead.
- it binds no `WriteTreeToXML`, but its `FileLogger` is BT.CPP's FileLogger2, whose
  header is `WriteTreeToXML(tree, true, true)`: BT.CPP's own re-serialisation is read
  from there.
"""

from __future__ import annotations

import glob
import json
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

from gridbt.bt.tree import build_tree
from gridbt.mission.legs import plan_legs
from gridbt.mission.loading import load_mission
from gridbt.telemetry.groot import btlog
from gridbt.telemetry.groot.model import BUILTIN_IDS, from_behaviour, from_state
from gridbt.telemetry.groot.recorder import BtlogRecorder
from gridbt.telemetry.groot.xml import tree_xml
from gridbt.telemetry.trace import TreeState

bt = pytest.importorskip("behaviortreepy")

MISSIONS = sorted(glob.glob(str(Path(__file__).resolve().parents[2] / "missions" / "*.yaml")))
CODES = {"IDLE": 0, "RUNNING": 1, "SUCCESS": 2, "FAILURE": 3}


def mission_xml(path: str) -> str:
    """What `gridbt dot MISSION -o tree.xml` writes."""
    mission = load_mission(path, None)
    legs = plan_legs(mission, ties=False)
    root = build_tree(mission, leg_motions=[leg.motions for leg in legs]).root
    return tree_xml(from_behaviour(root))


def without_ports(xml: str) -> str:
    """The XML with only `name` and `_uid` on the tree's elements (module doc)."""
    root = ET.fromstring(xml)
    for elem in root.find("BehaviorTree").iter():  # type: ignore[union-attr]
        if elem.tag == "BehaviorTree":
            continue
        for key in list(elem.attrib):
            if key not in ("name", "_uid"):
                del elem.attrib[key]
    return ET.tostring(root, encoding="unicode")


def uid_map(xml: str) -> dict[int, tuple[str, str]]:
    """uid -> (tag, name) of every tree element with a `_uid`."""
    root = ET.fromstring(xml)
    return {int(e.attrib["_uid"]): (e.tag, e.attrib.get("name", ""))
            for e in root.iter() if "_uid" in e.attrib}


def factory_for(xml: str, returns: dict[int, int]) -> object:
    """A factory with every custom ID of `xml` registered as a leaf that returns
    `returns[uid]` (a StatefulActionNode for an Action, a condition for a Condition)."""
    factory = bt.BehaviorTreeFactory()
    status = [bt.NodeStatus.IDLE, bt.NodeStatus.RUNNING, bt.NodeStatus.SUCCESS,
              bt.NodeStatus.FAILURE]

    def ret(node: object) -> object:
        return status[returns.get(node.uid(), 1)]  # type: ignore[attr-defined]

    models = ET.fromstring(xml).find("TreeNodesModel")
    assert models is not None
    for model in models:
        if model.tag == "Condition":
            factory.register_simple_condition(model.attrib["ID"], ret)
        elif model.tag == "Action":
            factory.register_simple_stateful_action(model.attrib["ID"], ret, ret,
                                                    lambda node: None)
        else:
            raise AssertionError(f"custom {model.tag} {model.attrib['ID']}: behaviortreepy "
                                 "cannot register it")
    return factory


def btcpp_serialisation(tree: object, tmp_path: Path) -> btlog.Btlog:
    """BT.CPP's WriteTreeToXML of a built tree, from its FileLogger2's header."""
    path = tmp_path / "btcpp_header.btlog"
    logger = bt.FileLogger(tree, str(path))
    del logger
    return btlog.read(str(path))


@pytest.mark.parametrize("path", MISSIONS, ids=lambda p: Path(p).stem)
def test_btcpp_parses_every_mission_and_numbers_it_the_same(path: str, tmp_path: Path) -> None:
    xml = mission_xml(path)
    ours = uid_map(xml)
    assert sorted(ours) == list(range(1, len(ours) + 1))  # pre-order from 1, no gaps
    root = ET.fromstring(xml)
    assert root.attrib == {"BTCPP_format": "4", "main_tree_to_execute": "MainTree"}
    # every custom ID is declared once with its kind and the ports its nodes carry
    models = {m.attrib["ID"]: m for m in root.find("TreeNodesModel")}  # type: ignore[union-attr]
    for elem in root.find("BehaviorTree").iter():  # type: ignore[union-attr]
        if elem.tag in ("BehaviorTree", *BUILTIN_IDS):
            continue
        declared = {p.attrib["name"] for p in models[elem.tag].findall("input_port")}
        assert set(elem.attrib) - {"name", "_uid"} <= declared, elem.tag
    tree = factory_for(xml, {}).create_tree_from_text(without_ports(xml))  # type: ignore[attr-defined]
    theirs = uid_map(btcpp_serialisation(tree, tmp_path).xml)
    assert theirs == ours


def test_btcpp_reserialisation_keeps_a_mission_with_stops(tmp_path: Path) -> None:
    """The three-stop mission (NodeActions as SequenceWithMemory, 101 nodes) also reads
    back with BT.CPP's kinds: every control and leaf type BT.CPP reports is ours."""
    xml = mission_xml(str(Path(MISSIONS[0]).parent / "lab_three_stops.yaml"))
    tree = factory_for(xml, {}).create_tree_from_text(without_ports(xml))  # type: ignore[attr-defined]
    back = ET.fromstring(btcpp_serialisation(tree, tmp_path).xml)
    kinds = {m.attrib["ID"]: m.tag for m in back.find("TreeNodesModel")}  # type: ignore[union-attr]
    ours = {m.attrib["ID"]: m.tag for m in ET.fromstring(xml).find("TreeNodesModel")}  # type: ignore[union-attr]
    assert all(kinds[k] == v for k, v in ours.items())
    assert "SequenceWithMemory" in {tag for tag, _ in uid_map(xml).values()}


# ----- FileLogger2 driven by the same leaf statuses -----------------------------------
@pytest.fixture(scope="module")
def lab_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """`gridbt run missions/lab_a_to_i.yaml --trace T --btlog B` (the real command)."""
    from gridbt.cli.main import main

    tmp = tmp_path_factory.mktemp("lab")
    trace, log = tmp / "lab.jsonl", tmp / "lab.btlog"
    lab = str(Path(MISSIONS[0]).parent / "lab_a_to_i.yaml")
    assert main(["run", lab, "--trace", str(trace), "--btlog", str(log),
                 "--no-display"]) == 0
    return trace, log


def btcpp_transitions(trace: Path, tmp_path: Path) -> list[list[tuple[int, int]]]:
    """BT.CPP's own FileLogger2 on a BT.CPP tree built from the exported XML of the run's
    tree, ticked once per trace record, each leaf returning the status gridbt recorded
    for it after that tick (INVALID: RUNNING); a record with the root INVALID is
    `haltTree()`, a record that repeats a finished tree is no tick. When the tree changes
    shape (a re-plan, the next stop's leg), that tree is halted and a new one is built:
    one list of (uid, status) per tree."""
    state = TreeState()
    records = [json.loads(line) for line in trace.read_text().splitlines()]
    returns: dict[int, int] = {}
    paths: list[Path] = []
    tree = logger = tree_view = None
    done = False
    for rec in records:
        if state.apply(rec):
            if tree is not None:
                tree.halt_tree()
                del logger
            tree_view = from_state(state)
            assert tree_view is not None
            xml = tree_xml(tree_view)
            tree = factory_for(xml, returns).create_tree_from_text(without_ports(xml))  # type: ignore[attr-defined]
            paths.append(tmp_path / f"btcpp{len(paths)}.btlog")
            logger = bt.FileLogger(tree, str(paths[-1]))
            done = False
        assert tree is not None and tree_view is not None
        root = state.status[tree_view.root.key]
        if root == "INVALID":
            tree.halt_tree()
            done = False
            continue
        if done and not rec.get("changes"):
            continue
        returns.clear()
        for node in tree_view.nodes:
            if node.kind in ("Action", "Condition"):
                st = state.status[node.key]
                returns[node.uid] = CODES["RUNNING"] if st == "INVALID" else CODES[st]
        tree.tick_once()
        done = root in ("SUCCESS", "FAILURE")
    del logger, tree
    return [[(t.uid, t.status) for t in btlog.read(str(p)).transitions] for p in paths]


def test_btlog_has_btcpp_fileloggers_transitions(lab_run: tuple[Path, Path],
                                                 tmp_path: Path) -> None:
    trace, log = lab_run
    ours = btlog.read(str(log))
    (theirs,) = btcpp_transitions(trace, tmp_path)        # the lab run keeps one tree
    assert len(theirs) > 1000
    assert [(t.uid, t.status) for t in ours.transitions] == theirs
    # the IDLE resets are there: every guard's condition goes FAILURE -> IDLE each tick
    assert sum(1 for t in ours.transitions if t.uid == 5 and t.status == 0) > 100
    # timestamps only grow, from 0, at the tick period (20 Hz: 50 ms)
    stamps = [t.usec for t in ours.transitions]
    assert stamps[0] == 0 and stamps == sorted(stamps)
    assert {s % 50_000 for s in stamps} == {0}


def test_run_and_replay_write_the_same_btlog(lab_run: tuple[Path, Path],
                                             tmp_path: Path) -> None:
    from gridbt.cli.main import main

    trace, log = lab_run
    again = tmp_path / "again.btlog"
    assert main(["replay", str(trace), "--btlog", str(again)]) == 0
    a, b = btlog.read(str(log)), btlog.read(str(again))
    assert a.xml == b.xml
    assert [(t.usec, t.uid, t.status) for t in a.transitions] == \
        [(t.usec, t.uid, t.status) for t in b.transitions]


def test_replay_of_the_trace_feeds_the_same_recorder(lab_run: tuple[Path, Path],
                                                     tmp_path: Path) -> None:
    """The recorder fed the records by hand gives the file `--btlog` wrote."""
    trace, log = lab_run
    rec = BtlogRecorder(str(tmp_path / "by_hand.btlog"), first_usec=btlog.read(str(log)).first_usec)
    for line in trace.read_text().splitlines():
        rec.feed(json.loads(line))
    assert rec.close() == [str(tmp_path / "by_hand.btlog")]
    assert (tmp_path / "by_hand.btlog").read_bytes() == log.read_bytes()


@pytest.mark.parametrize("name", [pytest.param("lab_three_stops", marks=pytest.mark.slow),
                                  "lab_obstacle_dg"])
def test_btlog_files_of_a_changing_tree_match_btcpp(name: str, tmp_path: Path) -> None:
    """A mission with stops (each leg planned when it starts) and one that re-plans around
    an obstacle: one .btlog per tree, each with BT.CPP's transitions for it."""
    from gridbt.cli.main import main

    path = str(Path(MISSIONS[0]).parent / f"{name}.yaml")
    trace, log = tmp_path / "run.jsonl", tmp_path / "run.btlog"
    main(["run", path, "--trace", str(trace), "--btlog", str(log), "--no-display"])
    theirs = btcpp_transitions(trace, tmp_path)
    assert len(theirs) >= 2
    ours = [btlog.read(str(tmp_path / ("run.btlog" if i == 0 else f"run-{i + 1}.btlog")))
            for i in range(len(theirs))]
    assert not (tmp_path / f"run-{len(theirs) + 1}.btlog").exists()
    for mine, bts in zip(ours, theirs):
        assert [(t.uid, t.status) for t in mine.transitions] == bts
    # each file but the last ends with the tree halted: every node's last status is IDLE
    for mine in ours[:-1]:
        last = {t.uid: t.status for t in mine.transitions}
        assert set(last.values()) == {0}
    assert all(a.xml != b.xml for a, b in zip(ours, ours[1:]))
    assert ours[1].transitions[0].usec >= ours[0].transitions[-1].usec


def test_gridbt_dot_writes_the_xml(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from gridbt.cli.main import main

    lab = str(Path(MISSIONS[0]).parent / "lab_a_to_i.yaml")
    out = tmp_path / "tree.xml"
    assert main(["dot", lab, "-o", str(out)]) == 0
    assert out.read_text() == mission_xml(lab)
    assert f"wrote {out}" in capsys.readouterr().err
    assert main(["dot", lab, "-o", str(tmp_path / "tree.json")]) == 2
    assert ".xml" in capsys.readouterr().err              # the choices include .xml
