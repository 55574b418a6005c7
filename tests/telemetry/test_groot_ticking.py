"""gridbt's copy of BT.CPP's tick rules against BT.CPP itself, node kind by node kind, and
the .btlog byte layout against a vector written by hand from bt_file_logger_v2.cpp."""

from __future__ import annotations

import random
import struct
from pathlib import Path

import pytest

from gridbt.telemetry.groot import btlog
from gridbt.telemetry.groot.model import BtNode, number
from gridbt.telemetry.groot.recorder import segment_path
from gridbt.telemetry.groot.ticking import BtTicker
from gridbt.telemetry.groot.xml import tree_xml


def test_btlog_layout_by_hand() -> None:
    xml = "<root/>"                                           # 7 bytes
    data = btlog.header(xml, 0x0102030405060708) + btlog.transition(0x0A0B0C0D0E0F, 513, 3)
    assert data[0:18] == b"BTCPP4-FileLogger2"              # 0-17 magic
    assert data[18] == 1                                      # 18 protocol
    assert data[19:23] == bytes([7, 0, 0, 0])                 # 19-22 XML length, int32 LE
    assert data[23:30] == b"<root/>"                          # 23-29 the XML
    assert data[30:38] == bytes([8, 7, 6, 5, 4, 3, 2, 1])     # 30-37 first µs, int64 LE
    assert data[38:44] == bytes([0x0F, 0x0E, 0x0D, 0x0C, 0x0B, 0x0A])  # 6-byte µs offset
    assert data[44:46] == bytes([1, 2])                       # uid 513, uint16 LE
    assert data[46] == 3                                      # FAILURE
    assert len(data) == 47
    log = btlog.parse(data)
    assert (log.xml, log.first_usec) == (xml, 0x0102030405060708)
    assert log.transitions == [btlog.Transition(0x0A0B0C0D0E0F, 513, 3)]
    with pytest.raises(ValueError, match="magic"):
        btlog.parse(b"BTCPP3" + data[6:])
    with pytest.raises(ValueError, match="truncated"):
        btlog.parse(data[:-1])


def test_segment_names() -> None:
    assert segment_path("out/run.btlog", 1) == "out/run.btlog"
    assert segment_path("out/run.btlog", 3) == str(Path("out/run-3.btlog"))


def _leaf(tag: str, kind: str = "Action") -> BtNode:
    return BtNode(0, tag, kind, tag.lower(), {})


def every_kind() -> BtNode:
    """A tree with each control and decorator BT.CPP has that gridbt maps to."""
    def ctl(tag: str, *kids: BtNode, **ports: str) -> BtNode:
        return BtNode(0, tag, "Control" if tag not in ("Inverter", "ForceSuccess",
                                                       "ForceFailure") else "Decorator",
                      tag.lower(), dict(ports), None, list(kids))

    return ctl("Sequence",
               ctl("ReactiveFallback", _leaf("C1", "Condition"),
                   ctl("ReactiveSequence", _leaf("C2", "Condition"), _leaf("A1")),
                   # yields after a child done from IDLE: the reactive parent halts the
                   # others and the tree is ticked again at once (the wake-up signal)
                   ctl("SequenceWithMemory", _leaf("D1"), _leaf("D2"), _leaf("D3"))),
               ctl("Fallback", ctl("Inverter", _leaf("A2")), _leaf("A3")),
               ctl("SequenceWithMemory", _leaf("A4"), ctl("ForceSuccess", _leaf("A5")),
                   _leaf("A6")),
               ctl("Parallel", _leaf("A7"), ctl("ForceFailure", _leaf("A8")), _leaf("A9"),
                   success_count="2", failure_count="2"),
               ctl("Parallel", _leaf("B1"), _leaf("B2"), success_count="-1", failure_count="1"))


@pytest.mark.parametrize("seed", range(1, 9))
def test_ticker_makes_btcpps_transitions(seed: int, tmp_path: Path) -> None:
    """Random leaf returns for 300 ticks, with a halt now and then: the same transitions
    from gridbt's ticker and from BT.CPP's FileLogger2 on the same XML."""
    bt = pytest.importorskip("behaviortreepy")
    from test_groot_btcpp import factory_for

    tree = number(every_kind())
    xml = tree_xml(tree)
    returns: dict[int, int] = {}
    btcpp = factory_for(xml, returns).create_tree_from_text(xml)  # type: ignore[attr-defined]
    path = tmp_path / "kinds.btlog"
    logger = bt.FileLogger(btcpp, str(path))
    ours = BtTicker(tree)
    rng = random.Random(seed)
    leaves = [n for n in tree.nodes if not n.children]
    for i in range(300):
        if i % 37 == 36:
            btcpp.halt_tree()
            ours.halt()
            continue
        returns.clear()
        for leaf in leaves:
            choices = (2, 3) if leaf.kind == "Condition" else (1, 1, 2, 3)
            returns[leaf.uid] = rng.choice(choices)
        btcpp.tick_once()
        ours.tick(dict(returns))
    del logger
    theirs = [(t.uid, t.status) for t in btlog.read(str(path)).transitions]
    assert len(theirs) > 1000
    assert ours.transitions == theirs


def test_btlog_bad_paths_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from gridbt.cli.main import main

    lab = str(Path(__file__).resolve().parents[2] / "missions" / "lab_a_to_i.yaml")
    assert main(["run", lab, "--btlog", str(tmp_path / "run.txt")]) == 2
    assert "--btlog" in capsys.readouterr().err
    assert main(["run", lab, "--btlog", str(tmp_path / "nope" / "run.btlog")]) == 2
    trace = tmp_path / "t.jsonl"
    trace.write_text('{"t": 0, "tick": 1, "status": "RUNNING"}\n')
    assert main(["replay", str(trace), "--btlog", str(tmp_path / "x.log")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 2 and "gridbt: error: --btlog" in err
    # a trace without the tree (an older gridbt): one line, no file
    assert main(["replay", str(trace), "--btlog", str(tmp_path / "x.btlog")]) == 2
    err = capsys.readouterr().err
    assert "no tree" in err and err.count("\n") == 1 and not (tmp_path / "x.btlog").exists()
    old = '{"t": 0, "tick": 1, "status": "RUNNING", "tree": [{"id": 0, "name": "M", '
    trace.write_text(old + '"kind": "Sequence", "parent": null, "index": 0}]}\n')
    assert main(["replay", str(trace), "--btlog", str(tmp_path / "x.btlog")]) == 2
    assert "older gridbt" in capsys.readouterr().err
    assert struct.calcsize("<HB") == 3   # the transition's uid + status, as BT.CPP packs them
