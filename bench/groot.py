"""Groot2 live server benchmark: what `--groot` costs a tick.

Runs the lab mission A→I on the simulator three times in the same process:

1. baseline: no server; every `Executive.step` (sense, tick, safe stop, trace record,
   observers) is timed;
2. server, no client: the same, with the `GrootServer` observer; its own time in each
   tick (the snapshot) is timed apart;
3. server with a client polling like Groot2 does (STATUS every 20 ms, the BLACKBOARD
   every 200 ms, the tree once): the snapshot now includes the blackboard copy, and the
   server thread competes for the interpreter with the tick. The blackboard is copied
   in every tick here (the server's limit of one copy per 0.1 s is lifted): the
   simulator runs faster than wall time, and a real run at 20 Hz copies every other
   tick, so this is the worst case.

Each is run `N` times (default 3, interleaved; `python bench/groot.py N`) and the run
with the least total step time is kept. Printed: per run the median and total step
time, the observer's share of the step (its total against the steps' total and its
median against the median step; the larger is held to the target, ≤ 10 %), and the
step time of runs 2 and 3 against run 1 (the whole cost of the server to a tick, the
thread included).
Run: `.venv/bin/python bench/groot.py`.
"""

from __future__ import annotations

import statistics
import struct
import sys
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gridbt.app.runner import RunOptions, run_mission  # noqa: E402
from gridbt.executive.loop import Executive  # noqa: E402
from gridbt.mission.loading import load_mission  # noqa: E402
from gridbt.telemetry.groot import server as groot_server  # noqa: E402
from gridbt.telemetry.groot.server import GrootServer  # noqa: E402

LAB = Path(__file__).resolve().parents[1] / "missions" / "lab_a_to_i.yaml"


class Timed(GrootServer):
    """The server with its observer call timed."""

    times: list[float]

    def __call__(self, ex: Any) -> None:
        t0 = time.perf_counter()
        super().__call__(ex)
        self.times.append(time.perf_counter() - t0)


def run(server: GrootServer | None) -> list[float]:
    """One lab run; the wall time of every executive step."""
    steps: list[float] = []
    original = Executive.step

    def step(self: Executive) -> Any:
        t0 = time.perf_counter()
        try:
            return original(self)
        finally:
            steps.append(time.perf_counter() - t0)

    options = RunOptions()
    if server is not None:
        options.observers.append(server)
    Executive.step = step  # type: ignore[method-assign]
    try:
        summary, _ = run_mission(load_mission(str(LAB), None), options)
    finally:
        Executive.step = original  # type: ignore[method-assign]
    assert summary.status == "SUCCESS", summary.reason
    return steps


def poll(port: int, stop: threading.Event, counts: dict[str, int]) -> None:
    """Groot2's polling, by the protocol header (groot2_protocol.h)."""
    import zmq

    ctx = zmq.Context()
    sock = ctx.socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect(f"tcp://127.0.0.1:{port}")

    def ask(kind: str, *more: bytes) -> None:
        sock.send_multipart([bytes([2, ord(kind)]) + struct.pack("<I", counts["n"]), *more])
        sock.recv_multipart()
        counts["n"] += 1
        counts[kind] = counts.get(kind, 0) + 1

    try:
        ask("T")
        last_bb = 0.0
        while not stop.is_set():
            ask("S")
            if time.monotonic() - last_bb > 0.2:
                ask("B", b"MainTree")
                last_bb = time.monotonic()
            time.sleep(0.02)
    finally:
        sock.close(0)
        ctx.term()


def report(name: str, steps: list[float], base: list[float] | None,
           observer: list[float] | None) -> float:
    med, total = statistics.median(steps) * 1e3, sum(steps) * 1e3
    line = f"{name:<22} steps {len(steps):4d}  median {med:6.3f} ms  total {total:8.1f} ms"
    share = 0.0
    if observer:
        share = sum(observer) / sum(steps)
        obs = statistics.median(observer) * 1e3
        share = max(share, obs / med)
        line += (f"  observer {obs:6.3f} ms median, {sum(observer) / sum(steps):5.1%} of "
                 f"the steps' total, {obs / med:5.1%} of the median step")
    if base:
        ratio, mratio = sum(steps) / sum(base), med / (statistics.median(base) * 1e3)
        line += f"  step / baseline {ratio:5.2f}x (median {mratio:4.2f}x)"
    print(line)
    return share


def quiet_run() -> tuple[list[float], list[float]]:
    server = Timed("127.0.0.1", 0)
    server.times = []
    try:
        return run(server), server.times
    finally:
        server.close()


def busy_run(counts: dict[str, int]) -> tuple[list[float], list[float]]:
    groot_server.BB_EVERY_S = 0.0               # the worst case: a copy in every tick
    server = Timed("127.0.0.1", 0)
    server.times = []
    stop = threading.Event()
    client = threading.Thread(target=poll, args=(server.port, stop, counts))
    client.start()
    time.sleep(0.1)
    try:
        return run(server), server.times
    finally:
        stop.set()
        client.join()
        server.close()


def best(runs: list[tuple[list[float], list[float]]]) -> tuple[list[float], list[float]]:
    """The run with the least total step time (the one the shared machine disturbed least)."""
    return min(runs, key=lambda r: sum(r[0]))


def main() -> None:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    run(None)                                   # warm-up (imports, caches)
    counts = {"n": 0}
    bases, quiets, busies = [], [], []
    for _ in range(repeats):                    # interleaved, so drift hits all three
        bases.append((run(None), []))
        quiets.append(quiet_run())
        busies.append(busy_run(counts))
    base = best(bases)[0]
    report("baseline (no server)", base, None, None)
    share1 = report("server, no client", *best(quiets)[:1], base, best(quiets)[1])
    share2 = report("server + Groot2 client", *best(busies)[:1], base, best(busies)[1])
    print(f"client requests: {counts.get('S', 0)} STATUS, {counts.get('B', 0)} BLACKBOARD, "
          f"{counts.get('T', 0)} FULLTREE")
    worst = max(share1, share2)
    print(f"live server in the tick: {worst:.1%} of a step (target <= 10 %): "
          f"{'OK' if worst <= 0.10 else 'OVER'}")


if __name__ == "__main__":
    main()
