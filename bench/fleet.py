"""VDA 5050 benchmark: state latency and CPU per vehicle with N gridbt vehicles on one broker.

N simulated vehicles (wall time, standing) run in this process, each its own MQTT session;
a master peer sends each of them orders over a missing edge, one every 20-60 ms at random.
Each is an event (the vehicle refuses it with noRouteError) and its state message carries
the order's id: the latency is from the moment the vehicle took the order to the moment the
peer received that state from the broker (one clock, this process). Baseline measured in
the same run: a bare MQTT message from one client to another over the same broker (the
floor no vehicle can beat). CPU per vehicle: this process's CPU time over an idle window,
less the same window with no vehicles, divided by N.

The broker is mosquitto on 127.0.0.1 when installed (`--broker amqtt` for the in-process
one; it shares this process's CPU). Vehicles in one process stand still: the behaviour
tree's blackboard is per process, so driving vehicles run one process each
(`gridbt agv --robot`). Run: `python bench/fleet.py [--sizes 1 5 20] [--quick]`.
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import sys
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import paho.mqtt.client as mqtt  # noqa: E402

from gridbt.fleet.settings import Vda5050Config  # noqa: E402
from gridbt.fleet.vehicle import Vehicle, VehicleOptions  # noqa: E402
from gridbt.mission.loading import load_mission  # noqa: E402
from tests.fleet.fleet_kit import amqtt_broker, mosquitto_broker, order  # noqa: E402

LAB = ROOT / "missions" / "lab_a_to_i.yaml"


class TimedVehicle(Vehicle):
    """A vehicle that notes when it takes each order (the event)."""

    def __init__(self, *a: Any, **kw: Any) -> None:
        super().__init__(*a, **kw)
        self.taken: dict[str, float] = {}

    def take_order(self, data: dict[str, Any]) -> None:
        self.taken[str(data.get("orderId"))] = time.monotonic()
        super().take_order(data)


class Master:
    """The peer: sends orders, notes when each state answering one arrives."""

    def __init__(self, port: int) -> None:
        self.got: dict[str, float] = {}
        self.echo: dict[int, float] = {}
        self.client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2)
        self.client.on_message = self._on_message
        ready = threading.Event()
        self.client.on_subscribe = lambda *a: ready.set()
        self.client.connect("127.0.0.1", port)
        self.client.loop_start()
        self.client.subscribe([("uagv/v2/gridbt/+/state", 0), ("bench/echo", 0)])
        ready.wait(5)

    def _on_message(self, client: Any, userdata: Any, msg: Any) -> None:
        now = time.monotonic()
        data = json.loads(msg.payload)
        if msg.topic == "bench/echo":
            self.echo[int(data["n"])] = now - float(data["t"])
            return
        for err in data.get("errors", []):
            for ref in err.get("errorReferences", []):
                if ref["referenceKey"] == "orderId":
                    self.got.setdefault(ref["referenceValue"], now)

    def close(self) -> None:
        self.client.disconnect()
        self.client.loop_stop()


def bare_mqtt(port: int, count: int) -> list[float]:
    """One client to another over the broker: send → receive, s."""
    master = Master(port)
    sender = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2)
    sender.connect("127.0.0.1", port)
    sender.loop_start()
    for n in range(count):
        sender.publish("bench/echo", json.dumps({"n": n, "t": time.monotonic()}))
        time.sleep(random.uniform(0.01, 0.03))
    time.sleep(0.5)
    sender.disconnect()
    sender.loop_stop()
    master.close()
    return list(master.echo.values())


def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


def cpu_over(seconds: float) -> float:
    c0 = time.process_time()
    time.sleep(seconds)
    return time.process_time() - c0


def run_size(port: int, n: int, orders: int, idle_s: float) -> dict[str, float]:
    mission = load_mission(LAB)
    cfg = Vda5050Config(broker=f"mqtt://127.0.0.1:{port}", visualization_interval_s=0)
    vehicles = [TimedVehicle(mission, VehicleOptions(f"v{i}", cfg, realtime=True))
                for i in range(n)]
    stop = threading.Event()
    threads = []
    for v in vehicles:
        v.open()
        t = threading.Thread(target=v.run, args=(stop,), daemon=True)
        t.start()
        threads.append(t)
    master = Master(port)
    try:
        time.sleep(1.0)
        cpu = cpu_over(idle_s)
        sent: list[tuple[int, str]] = []
        for k in range(orders):
            for i in random.sample(range(n), n):
                oid = f"b{i}-{k}"
                body = order(oid, ["A", "E"], serial=f"v{i}", positions=False)
                master.client.publish(f"uagv/v2/gridbt/v{i}/order", json.dumps(body))
                sent.append((i, oid))
            time.sleep(random.uniform(0.02, 0.06))
        time.sleep(1.5)
        lat = [master.got[oid] - vehicles[i].taken[oid] for i, oid in sent
               if oid in master.got and oid in vehicles[i].taken]
    finally:
        stop.set()
        for t in threads:
            t.join(10)
        for v in vehicles:
            v.close()
        master.close()
    return {"n": n, "events": len(sent), "answered": len(lat),
            "median_ms": 1000 * statistics.median(lat) if lat else float("nan"),
            "p99_ms": 1000 * pct(lat, 0.99) if lat else float("nan"), "cpu_s": cpu}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[1, 5, 20])
    p.add_argument("--quick", action="store_true", help="few events, short windows")
    p.add_argument("--broker", choices=("mosquitto", "amqtt"), default="mosquitto")
    args = p.parse_args()
    orders, idle_s = (5, 1.0) if args.quick else (40, 3.0)
    random.seed(1)
    use_mosquitto = args.broker == "mosquitto"
    try:
        broker = mosquitto_broker() if use_mosquitto else amqtt_broker()
        port = broker.__enter__()
    except BaseException:   # pytest.skip when mosquitto is missing
        use_mosquitto = False
        broker = amqtt_broker()
        port = broker.__enter__()
    try:
        base = bare_mqtt(port, 50 if not args.quick else 10)
        base_med, base_p99 = 1000 * statistics.median(base), 1000 * pct(base, 0.99)
        idle_cpu = cpu_over(idle_s)
        print(f"broker: {'mosquitto' if use_mosquitto else 'amqtt (in this process)'} on "
              f"127.0.0.1; idle window {idle_s:g} s")
        print(f"{'':28s} {'events':>7s} {'median ms':>10s} {'p99 ms':>8s} {'×bare':>6s} "
              f"{'CPU/vehicle %':>14s}")
        print(f"{'bare MQTT (baseline)':28s} {len(base):7d} {base_med:10.2f} {base_p99:8.2f} "
              f"{1.0:6.2f} {'':>14s}")
        for n in args.sizes:
            r = run_size(port, n, orders, idle_s)
            per = 100.0 * max(0.0, r["cpu_s"] - idle_cpu) / idle_s / n
            print(f"{'state latency, N = ' + str(n):28s} {int(r['answered']):7d} "
                  f"{r['median_ms']:10.2f} {r['p99_ms']:8.2f} {r['median_ms'] / base_med:6.2f} "
                  f"{per:14.2f}")
            if r["answered"] < r["events"]:
                print(f"  note: {int(r['events'] - r['answered'])} of {int(r['events'])} "
                      "events had no state", flush=True)
    finally:
        broker.__exit__(None, None, None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
