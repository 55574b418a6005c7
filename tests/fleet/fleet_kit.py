"""Test kit for the VDA 5050 vehicle: a broker on 127.0.0.1 (amqtt in-process, or mosquitto
started from a config file), a peer that records every message on the broker, the
vda5050-sdk's 2.x JSON schemas as the judge, and a vehicle run in a thread."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

mqtt = pytest.importorskip("paho.mqtt.client")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def amqtt_broker() -> Iterator[int]:
    """An amqtt broker in this process on a free 127.0.0.1 port; yields the port."""
    amqtt_broker_mod = pytest.importorskip("amqtt.broker")
    port = free_port()
    loop = asyncio.new_event_loop()
    cfg = {"listeners": {"default": {"type": "tcp", "bind": f"127.0.0.1:{port}"}},
           "sys_interval": 0, "auth": {"allow-anonymous": True},
           "topic-check": {"enabled": False}}
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()

    async def start() -> Any:
        broker = amqtt_broker_mod.Broker(cfg, loop=loop)
        await broker.start()
        return broker

    broker = asyncio.run_coroutine_threadsafe(start(), loop).result(10)
    try:
        yield port
    finally:
        asyncio.run_coroutine_threadsafe(broker.shutdown(), loop).result(10)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(5)


@contextlib.contextmanager
def mosquitto_broker() -> Iterator[int]:
    """mosquitto (the Debian package) on a free 127.0.0.1 port, from its own config file."""
    exe = shutil.which("mosquitto") or (
        "/usr/sbin/mosquitto" if Path("/usr/sbin/mosquitto").exists() else None)
    if exe is None:
        pytest.skip("mosquitto is not installed (.ci/run installs it)")
    port = free_port()
    with tempfile.TemporaryDirectory() as tmp:
        conf = Path(tmp) / "mosquitto.conf"
        conf.write_text(f"listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\n")
        proc = subprocess.Popen([exe, "-c", str(conf)], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                with contextlib.suppress(OSError), socket.create_connection(
                        ("127.0.0.1", port), timeout=0.2):
                    break
                time.sleep(0.05)
            yield port
        finally:
            proc.terminate()
            proc.wait(5)


def start_agv(port: int, *extra: str) -> subprocess.Popen[str]:
    """`gridbt agv` on the lab mission as vehicle r1 (a state at least every 2 s)."""
    from tests.conftest import LAB, ROOT

    return subprocess.Popen(
        [sys.executable, "-m", "gridbt", "agv", str(LAB), "--serial-number", "r1",
         "--broker", f"mqtt://127.0.0.1:{port}", "--set", "vda5050.state_interval_s=2",
         *extra], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"})


def terminate_agv(proc: subprocess.Popen[str], timeout: float = 30.0) -> None:
    """SIGTERM: the vehicle process ends cleanly (exit 0)."""
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout) == 0, proc.stderr.read() if proc.stderr else ""


def end_agv(proc: subprocess.Popen[str], peer: Peer | None = None) -> None:
    """After a test: kill the vehicle process if it still runs, close the peer."""
    if proc.poll() is None:
        proc.kill()
        proc.wait(5)
    if peer is not None:
        peer.close()


class Peer:
    """A client subscribed to everything; `messages` holds (topic, payload dict, retained)."""

    def __init__(self, port: int, pattern: str = "#") -> None:
        self.port = port
        self.messages: list[tuple[str, dict[str, Any], bool]] = []
        self.cond = threading.Condition()
        self.client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2)
        self.client.on_message = self._on_message
        ready = threading.Event()
        self.client.on_subscribe = lambda *a: ready.set()
        self.client.connect("127.0.0.1", port)
        self.client.loop_start()
        self.client.subscribe(pattern, qos=1)
        assert ready.wait(5)

    def _on_message(self, client: Any, userdata: Any, msg: Any) -> None:
        with self.cond:
            self.messages.append((msg.topic, json.loads(msg.payload), bool(msg.retain)))
            self.cond.notify_all()

    def of(self, suffix: str) -> list[dict[str, Any]]:
        with self.cond:
            return [m for t, m, _ in self.messages if t.endswith("/" + suffix)]

    def wait_for(self, suffix: str, pred: Callable[[dict[str, Any]], bool],
                 timeout: float = 10.0) -> dict[str, Any]:
        """The first message on `.../suffix` (from the start) for which `pred` holds."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                for t, m, _ in self.messages:
                    if t.endswith("/" + suffix) and pred(m):
                        return m
                left = deadline - time.monotonic()
                if left <= 0:
                    last = [m for t, m, _ in self.messages if t.endswith("/" + suffix)][-1:]
                    raise AssertionError(f"no {suffix} message as wanted in {timeout} s; "
                                         f"last: {last}")
                self.cond.wait(left)

    def send(self, topic: str, body: dict[str, Any]) -> None:
        self.client.publish(topic, json.dumps(body), qos=1).wait_for_publish(5)

    def close(self) -> None:
        self.client.disconnect()
        self.client.loop_stop()


def schema_errors(name: str, message: dict[str, Any]) -> list[str]:
    """The vda5050-sdk's 2.x JSON schema's complaints about `message` (empty: valid)."""
    validation = pytest.importorskip("vda5050.validation")
    return list(validation.default_validator().errors(name, message))


#: the topics a vehicle publishes (each message on them is judged)
PUBLISHED = ("state", "connection", "visualization", "factsheet")


def all_valid(peer: Peer, judge: Callable[[str, dict[str, Any]], list[str]] | None = None,
              prefix: str = "") -> int:
    """Every message a vehicle published (on topics under `prefix`) passes `judge` (default:
    the vda5050-sdk's 2.x schemas); returns how many were judged."""
    judge = judge or schema_errors
    judged = 0
    for topic, message, _ in list(peer.messages):
        name = topic.rsplit("/", 1)[-1]
        if topic.startswith(prefix) and name in PUBLISHED:
            assert judge(name, message) == [], (name, message)
            judged += 1
    return judged


def header(seq: int, serial: str = "r1") -> dict[str, Any]:
    return {"headerId": seq, "timestamp": "2026-12-21T18:00:00.00Z", "version": "2.1.0",
            "manufacturer": "gridbt", "serialNumber": serial}


POS = {"A": (0.0, 0.0), "B": (1.0, 0.0), "C": (2.0, 0.0), "D": (0.0, 1.0), "E": (1.0, 1.0),
       "F": (2.0, 1.0), "G": (0.0, 2.0), "H": (1.0, 2.0), "I": (2.0, 2.0)}


def order(order_id: str, nodes: list[str], update: int = 0, first_seq: int = 0,
          released: int | None = None, actions: dict[str, list[dict[str, Any]]] | None = None,
          serial: str = "r1", positions: bool = True) -> dict[str, Any]:
    """An order over the lab grid's nodes (positions in metres from the lab3x3 layout);
    the first `released` nodes are the base (all by default)."""
    released = len(nodes) if released is None else released
    ns, es = [], []
    for i, n in enumerate(nodes):
        node: dict[str, Any] = {"nodeId": n, "sequenceId": first_seq + 2 * i,
                                "released": i < released,
                                "actions": list((actions or {}).get(n, []))}
        if positions:
            node["nodePosition"] = {"x": POS[n][0], "y": POS[n][1], "mapId": "lab3x3"}
        ns.append(node)
        if i:
            es.append({"edgeId": f"{nodes[i - 1]}{n}", "sequenceId": first_seq + 2 * i - 1,
                       "released": i < released, "startNodeId": nodes[i - 1], "endNodeId": n,
                       "actions": []})
    return {**header(update, serial), "orderId": order_id, "orderUpdateId": update,
            "nodes": ns, "edges": es}


def instant(actions: list[tuple[str, str]], serial: str = "r1",
            params: dict[str, list[dict[str, Any]]] | None = None) -> dict[str, Any]:
    return {**header(0, serial), "actions": [
        {"actionId": aid, "actionType": kind, "blockingType": "HARD",
         "actionParameters": (params or {}).get(aid, [])} for aid, kind in actions]}


class Run:
    """A vehicle served in a thread and a peer on its broker."""

    def __init__(self, vehicle: Any, peer: Peer, prefix: str) -> None:
        self.vehicle, self.peer, self.prefix = vehicle, peer, prefix

    def send_order(self, body: dict[str, Any]) -> None:
        self.peer.send(self.prefix + "order", body)

    def send_instant(self, body: dict[str, Any]) -> None:
        self.peer.send(self.prefix + "instantActions", body)

    def state(self, pred: Any, timeout: float = 20.0) -> dict[str, Any]:
        return self.peer.wait_for("state", pred, timeout)


@contextlib.contextmanager
def running_vehicle(version: str, judge: Callable[[str, dict[str, Any]], list[str]],
                    realtime: bool = False) -> Iterator[Run]:
    """The lab mission's robot (simulator, virtual time unless `realtime`) as vehicle r1 on
    an amqtt broker; at the end OFFLINE is awaited and every message it published is
    handed to `judge` (a list of complaints, empty when valid)."""
    from gridbt.fleet.settings import Vda5050Config
    from gridbt.fleet.vehicle import Vehicle, VehicleOptions
    from gridbt.mission.loading import load_mission
    from tests.conftest import LAB

    prefix = ("vda5050/v3" if version.startswith("3") else "uagv/v2") + "/gridbt/r1/"
    with amqtt_broker() as port:
        peer = Peer(port)
        cfg = Vda5050Config(broker=f"mqtt://127.0.0.1:{port}", state_interval_s=0.5,
                            visualization_interval_s=0.5, version=version)  # type: ignore[arg-type]
        vehicle = Vehicle(load_mission(LAB), VehicleOptions("r1", cfg, realtime=realtime))
        stop = threading.Event()
        vehicle.open()
        thread = threading.Thread(target=vehicle.run, args=(stop,), daemon=True)
        thread.start()
        try:
            yield Run(vehicle, peer, prefix)
        finally:
            stop.set()
            thread.join(30)
            vehicle.close()
            peer.wait_for("connection", lambda m: m["connectionState"] == "OFFLINE", 5)
            assert all_valid(peer, judge, prefix) > 0
            peer.close()
