"""`gridbt run --foxglove`: the Foxglove WebSocket live view, watched by a loopback client."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time

import py_trees
import pytest
from websockets.sync.client import connect

from gridbt.cli import main as cli
from gridbt.telemetry.recording import TOPICS
from tests import foxglove_wire as wire
from tests.conftest import mission_path

LAB = mission_path("lab_a_to_i")
SUBPROTOCOL = "foxglove.sdk.v1"


def read_url(proc: subprocess.Popen, timeout_s: float = 30.0) -> str:
    """The ws:// URL the run prints on stderr when it starts serving."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        if "Foxglove live view on " in line:
            return line.split("Foxglove live view on ", 1)[1].split()[0]
    raise AssertionError("the run never said where it serves")


def advertised(ws, topics: set[str], timeout_s: float = 10.0) -> dict[str, dict]:
    """Read text ops until every topic is advertised; topic -> channel."""
    channels: dict[str, dict] = {}
    deadline = time.monotonic() + timeout_s
    while not topics <= set(channels) and time.monotonic() < deadline:
        msg = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
        if isinstance(msg, str):
            op = json.loads(msg)
            if op["op"] == "advertise":
                channels.update({c["topic"]: c for c in op["channels"]})
    return channels


def test_loopback_client_receives_poses_from_a_realtime_run():
    proc = subprocess.Popen(
        [sys.executable, "-m", "gridbt", "run", LAB, "--realtime", "--json", "--no-display",
         "--foxglove", "127.0.0.1:0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = read_url(proc)
        assert url.startswith("ws://127.0.0.1:")
        with connect(url, subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
            first = json.loads(ws.recv(timeout=10))
            assert first["op"] == "serverInfo" and first["name"] == "gridbt"
            channels = advertised(ws, set(TOPICS))
            assert {t: c["schemaName"] for t, c in channels.items()} == TOPICS
            pose = channels["/robot/pose"]
            assert pose["encoding"] == "protobuf"
            ws.send(json.dumps({"op": "subscribe",
                                "subscriptions": [{"id": 7, "channelId": pose["id"]}]}))
            got = []
            deadline = time.monotonic() + 15
            while len(got) < 15 and time.monotonic() < deadline:
                msg = ws.recv(timeout=5)
                if isinstance(msg, bytes):
                    got.append(wire.ws_message_data(msg))
        assert len(got) == 15
        assert {sub for sub, _, _ in got} == {7}
        times = [t for _, t, _ in got]
        assert times == sorted(times) and len(set(times)) == len(times)
        # 20 Hz ticks in wall time: about 50 ms apart on the run's clock
        assert (times[-1] - times[0]) / 1e9 == pytest.approx(0.05 * (len(times) - 1), rel=0.3)
        poses = [wire.pose_in_frame(p) for _, _, p in got]
        assert {p["frame_id"] for p in poses} == {"world"}
        assert all(abs(p["x"]) < 0.1 for p in poses)           # on A→D: x near 0,
        assert poses[-1]["y"] > poses[0]["y"] > -0.05          # driving north
        proc.send_signal(signal.SIGINT)  # the operator quits: a clean safe stop
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 1, err
    assert json.loads(out)["reason"] == "quit"


@pytest.mark.hil  # asserts on wall time
def test_a_served_run_never_waits_for_a_viewer(capsys):
    py_trees.blackboard.Blackboard.clear()
    t0 = time.monotonic()
    rc = cli.main(["run", LAB, "--json", "--foxglove", "127.0.0.1:0"])
    assert rc == 0 and time.monotonic() - t0 < 30
    captured = capsys.readouterr()
    assert json.loads(captured.out)["status"] == "SUCCESS"  # stdout is still one object
    assert "Foxglove live view on ws://127.0.0.1:" in captured.err


def test_a_port_in_use_is_exit_2(capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert cli.main(["run", LAB, "--foxglove", f"127.0.0.1:{port}"]) == 2
    err = capsys.readouterr().err
    assert f"--foxglove 127.0.0.1:{port}: cannot listen" in err and "Traceback" not in err
