"""`gridbt run --groot`: a raw ZMQ client, written from BT.CPP's groot2_protocol.h, asks a
running mission for its tree and statuses; BT.CPP's own Groot2Publisher (behaviortreepy)
answers the same requests with replies of the same shape.

The client here is written from the header alone, not from gridbt's server:

    request part 1 (6 bytes):  [0] protocol = 2, [1] type ('T', 'S', 'B', …),
                               [2:6] unique_id (uint32, little-endian)
    reply part 1 (22 bytes):   [0:6] the request's header echoed, [6:22] tree UUID
    STATUS part 2:             per node, [0:2] uid (uint16 LE), [2] status
                               (0 IDLE 1 RUNNING 2 SUCCESS 3 FAILURE, 10+X idle after X)
    BLACKBOARD: request part 2 = "TreeID;…", reply part 2 = MessagePack {TreeID: {...}}
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
import textwrap
import threading
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

zmq = pytest.importorskip("zmq")
msgpack = pytest.importorskip("msgpack")

from gridbt.app.runner import RunOptions, run_mission  # noqa: E402
from gridbt.errors import InputError  # noqa: E402
from gridbt.executive.record import TickRecord  # noqa: E402
from gridbt.mission.loading import load_mission  # noqa: E402
from gridbt.telemetry.groot.model import STATUS_CODE  # noqa: E402
from gridbt.telemetry.groot.server import GrootServer, open_groot  # noqa: E402

LAB = str(Path(__file__).resolve().parents[2] / "missions" / "lab_a_to_i.yaml")


class RawClient:
    """Groot2's side of the protocol (module doc), on a REQ socket."""

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self.ctx = zmq.Context()
        self.sock = self.ctx.socket(zmq.REQ)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.setsockopt(zmq.RCVTIMEO, 3000)
        self.sock.connect(f"tcp://{host}:{port}")
        self.next_id = 0x01020304

    def ask(self, kind: str, *more: bytes) -> list[bytes]:
        self.next_id += 1
        head = bytes([2, ord(kind)]) + struct.pack("<I", self.next_id)
        self.sock.send_multipart([head, *more])
        reply = self.sock.recv_multipart()
        if reply[0] != b"error":
            assert len(reply[0]) == 22
            assert reply[0][0] == 2 and reply[0][1] == ord(kind)
            assert struct.unpack("<I", reply[0][2:6])[0] == self.next_id
        return reply

    def statuses(self) -> dict[int, int]:
        body = self.ask("S")[1]
        assert len(body) % 3 == 0
        return {struct.unpack_from("<H", body, i)[0]: body[i + 2] for i in range(0, len(body), 3)}

    def close(self) -> None:
        self.sock.close(0)
        self.ctx.term()


def uid_names(xml: bytes) -> dict[int, tuple[str, str]]:
    root = ET.fromstring(xml)
    return {int(e.attrib["_uid"]): (e.tag, e.attrib.get("name", ""))
            for e in root.iter() if "_uid" in e.attrib}


def run_paused_at(tick: int, server: GrootServer, check: object) -> str:
    """Run the lab mission with `server` observing; at `tick`, hold the run (in its tick
    observer) while `check(record)` talks to the server from this thread."""
    reached, release = threading.Event(), threading.Event()
    seen: dict[str, object] = {}

    def hold(rec: TickRecord) -> None:
        if rec.tick == tick:
            seen["rec"] = rec
            reached.set()
            release.wait(10)

    options = RunOptions()
    options.observers += [server, hold]
    out: dict[str, object] = {}
    worker = threading.Thread(
        target=lambda: out.setdefault("s", run_mission(load_mission(LAB, None), options)[0]))
    worker.start()
    try:
        assert reached.wait(60)
        check(seen["rec"])  # type: ignore[operator]
    finally:
        release.set()
        worker.join(60)
    return out["s"].status


def test_raw_client_gets_the_tree_and_live_statuses() -> None:
    server = open_groot("127.0.0.1:0")
    client = RawClient(server.port)
    try:
        def check(rec: TickRecord) -> None:
            tree = client.ask("T")
            names = uid_names(tree[1])
            nodes = list(rec.tree.iterate())
            assert len(names) == len(nodes)
            # pre-order from 1, as BT.CPP numbers them: uid -> the live node's name
            order = []
            stack = [rec.tree]
            while stack:
                node = stack.pop()
                order.append(node)
                stack.extend(reversed(node.children))
            assert [names[i + 1][1] for i in range(len(order))] == [n.name for n in order]
            st = client.statuses()
            assert sorted(st) == list(range(1, len(order) + 1))
            for i, node in enumerate(order):
                want = STATUS_CODE[node.status.name]
                assert st[i + 1] == want or (want == 0 and st[i + 1] in (0, 11, 12, 13))
            assert st[1] == 1                                  # Mission RUNNING
            assert any(order[u - 1].name.startswith("Follow line") and s == 1
                       for u, s in st.items())                 # a skill is driving
            # the blackboard: asked once, copied from the next tick (held here: empty)
            bb = msgpack.unpackb(client.ask("B", b"MainTree")[1])
            assert bb == {"MainTree": {}}
            assert client.ask("D")[1] == b"[]"
            assert client.ask("I", b"{}")[0] == b"error"
            assert client.ask("?")[0] == b"error"
            assert tree[0][6:22] == client.ask("S")[0][6:22]   # same tree id

        assert run_paused_at(40, server, check) == "SUCCESS"
        # after the run: the last snapshot is served, the blackboard filled in by then
        bb = msgpack.unpackb(client.ask("B", b"MainTree")[1])["MainTree"]
        assert "nav" in bb or any(k.endswith("nav") for k in bb)
        assert client.statuses()[1] in (2, 12)                 # the mission succeeded
    finally:
        client.close()
        server.close()


def test_server_listens_on_loopback_only() -> None:
    server = open_groot("0")
    try:
        endpoints = [s.getsockopt(zmq.LAST_ENDPOINT).decode()
                     for s in (server.server, server.publisher)]
        assert endpoints == [f"tcp://127.0.0.1:{server.port}",
                             f"tcp://127.0.0.1:{server.port + 1}"]
        listening = set()
        for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            addr, port = local.split(":")
            if state == "0A" and int(port, 16) in (server.port, server.port + 1):
                listening.add(addr)
        assert listening == {"0100007F"}                       # 127.0.0.1, little-endian
    finally:
        server.close()


def test_groot_flag_errors_are_one_line() -> None:
    for bad, words in (("example.org:1667", "not an IP address"), ("1667x", "not a port"),
                       ("65535", r"PORT\+1")):
        with pytest.raises(InputError, match=words):
            open_groot(bad)


def test_cli_run_with_groot_serves_and_ends(capsys: pytest.CaptureFixture[str]) -> None:
    from gridbt.cli.main import main

    assert main(["run", LAB, "--groot", "127.0.0.1:0", "--no-display"]) == 0
    assert "Groot2: connect to 127.0.0.1:" in capsys.readouterr().err


# ----- BT.CPP's own Groot2Publisher: replies of the same shape -------------------------
PUBLISHER = textwrap.dedent('''
    import json, struct, sys, zmq, msgpack
    import behaviortreepy as bt
    sys.path.insert(0, sys.argv[2])
    from test_groot_btcpp import factory_for, without_ports
    xml = open(sys.argv[1]).read()
    tree = factory_for(xml, {}).create_tree_from_text(without_ports(xml))
    pub = bt.Groot2Publisher(tree, 1667)
    for _ in range(3):
        tree.tick_once()
    ctx = zmq.Context(); s = ctx.socket(zmq.REQ); s.setsockopt(zmq.RCVTIMEO, 3000)
    s.connect("tcp://127.0.0.1:1667")
    out = {}
    for kind, more in (("T", []), ("S", []), ("B", [b"MainTree"]), ("D", [])):
        s.send_multipart([bytes([2, ord(kind)]) + struct.pack("<I", 7)] + more)
        r = s.recv_multipart()
        out[kind] = [r[0].hex()] + [p.hex() for p in r[1:]]
    print(json.dumps(out))
''')


def shape(kind: str, parts: list[bytes]) -> tuple[object, ...]:
    """What must agree between two servers: parts, header size and echo, payload form."""
    head = parts[0]
    base: tuple[object, ...] = (len(parts), len(head), head[:6].hex())
    if kind == "T":
        return base + (sorted(uid_names(parts[1]).items()),)
    if kind == "S":
        return base + (len(parts[1]) % 3, sorted(struct.unpack_from("<H", parts[1], i)[0]
                                                 for i in range(0, len(parts[1]), 3)))
    if kind == "B":
        return base + (sorted(msgpack.unpackb(parts[1])),)
    return base + (json.loads(parts[1]),)


@pytest.mark.skipif(shutil.which("unshare") is None or os.geteuid() != 0,
                    reason="BT.CPP's publisher binds every interface: run it in a private "
                           "network namespace (unshare -n, as root)")
def test_btcpp_groot2_publisher_replies_have_the_same_shape(tmp_path: Path) -> None:
    pytest.importorskip("behaviortreepy")
    from gridbt.telemetry.groot.model import from_behaviour
    from gridbt.telemetry.groot.xml import tree_xml

    server = open_groot("127.0.0.1:0")
    client = RawClient(server.port)
    ours: dict[str, tuple[object, ...]] = {}
    try:
        def check(rec: TickRecord) -> None:
            (tmp_path / "tree.xml").write_text(tree_xml(from_behaviour(rec.tree)))
            for kind, more in (("T", []), ("S", []), ("B", [b"MainTree"]), ("D", [])):
                ours[kind] = shape(kind, client.ask(kind, *more))

        assert run_paused_at(5, server, check) == "SUCCESS"
    finally:
        client.close()
        server.close()
    script = tmp_path / "publisher.py"
    script.write_text(PUBLISHER)
    # BT.CPP binds tcp://*:1667 and *:1668: only inside a namespace of its own, with lo up
    done = subprocess.run(
        ["unshare", "-n", "sh", "-c", 'ip link set lo up && exec "$0" "$@"', sys.executable,
         str(script), str(tmp_path / "tree.xml"), str(Path(__file__).parent)],
        capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]
    theirs = {k: [bytes.fromhex(p) for p in v] for k, v in json.loads(done.stdout).items()}
    for kind in ("T", "S", "B", "D"):
        assert shape(kind, theirs[kind])[:2] == ours[kind][:2], kind
        assert shape(kind, theirs[kind])[3:] == ours[kind][3:], kind
    assert theirs["S"][1] and len(theirs["S"][1]) == 3 * len(uid_names(theirs["T"][1]))


def test_btview_shows_the_running_tree() -> None:
    """btview (PyPI), a third-party Groot2-protocol monitor, draws the running mission."""
    btview = shutil.which("btview") or str(Path(sys.executable).with_name("btview"))
    if not Path(btview).exists():
        pytest.skip("btview is not installed")
    server = open_groot("127.0.0.1:0")
    shown: dict[str, str] = {}
    try:
        def check(rec: TickRecord) -> None:
            done = subprocess.run([btview, "snapshot", "--host", "127.0.0.1", "-p",
                                   str(server.port), "--uid", "--ascii", "--no-legend"],
                                  capture_output=True, text=True, timeout=60,
                                  env={**os.environ, "COLUMNS": "160", "NO_COLOR": "1"})
            shown["out"], shown["err"] = done.stdout, done.stderr

        assert run_paused_at(40, server, check) == "SUCCESS"
    finally:
        server.close()
    out = shown["out"]
    lines = out.splitlines()
    assert any("Mission [Sequence] #1" in ln and "RUNNING" in ln for ln in lines), shown
    assert any("Guarded execution [ReactiveFallback] #3" in ln for ln in lines), out
    assert any("[FollowLine]" in ln and "RUNNING" in ln for ln in lines), out


def _free_pair() -> int:
    """A port p with p and p + 1 free on 127.0.0.1 (the command binds both)."""
    import socket

    for _ in range(50):
        with socket.socket() as a:
            a.bind(("127.0.0.1", 0))
            port = a.getsockname()[1]
            with socket.socket() as b:
                try:
                    b.bind(("127.0.0.1", port + 1))
                except OSError:
                    continue
        return port
    raise AssertionError("no free pair of ports")


def test_gridbt_run_groot_serves_a_running_mission() -> None:
    """`gridbt run LAB --groot 127.0.0.1:PORT` in its own process; the raw client polls it
    while the mission runs and sees the skills take their turns."""
    port = _free_pair()
    proc = subprocess.Popen([sys.executable, "-m", "gridbt", "run", LAB, "--no-display",
                             "--groot", f"127.0.0.1:{port}"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    client = RawClient(port)
    client.sock.setsockopt(zmq.RCVTIMEO, 200)
    names: dict[int, tuple[str, str]] = {}
    running: list[set[int]] = []
    try:
        while proc.poll() is None:
            try:
                if not names:
                    reply = client.ask("T")
                    if reply[0] != b"error":
                        names = uid_names(reply[1])
                    continue
                st = client.statuses()
                running.append({u for u, s in st.items() if s == 1})
            except zmq.Again:                     # not listening yet, or gone: a new socket
                client.close()
                client = RawClient(port)
                client.sock.setsockopt(zmq.RCVTIMEO, 200)
    finally:
        client.close()
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert f"Groot2: connect to 127.0.0.1:{port}" in err
    assert names and names[1] == ("Sequence", "Mission")
    skills = {u for seen in running for u in seen if names[u][0] in ("FollowLine", "Turn")}
    assert len(skills) >= 2, (len(running), skills)       # more than one skill seen driving
    assert all(1 in seen for seen in running if seen)      # the Mission runs while anything does


def test_a_replan_gives_the_tree_a_new_id() -> None:
    """Groot2 asks for the tree again when the reply's tree id changes: it changes when a
    re-plan installs a new route, and only then."""
    from gridbt.telemetry.groot.server import Snapshotter

    snap = Snapshotter()
    seen: list[tuple[bytes, str, int]] = []

    def keep(rec: TickRecord) -> None:
        s = snap.snapshot
        assert s is not None and len(s.status) == 3 * s.nodes
        seen.append((s.tree_id, s.xml, rec.tick))

    options = RunOptions()
    options.observers += [snap, keep]
    dg = str(Path(LAB).with_name("lab_obstacle_dg.yaml"))
    summary, ex = run_mission(load_mission(dg, None), options)
    ids = [tid for tid, _, _ in seen]
    changes = [i for i in range(1, len(ids)) if ids[i] != ids[i - 1]]
    replans = [e for e in ex.event_log if e.get("event") == "replanned"]
    assert replans and len(changes) == len(replans)
    for i in changes:
        assert seen[i][1] != seen[i - 1][1]            # a new XML with the new route
