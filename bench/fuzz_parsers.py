"""Fuzz each byte parser of the robot and camera links for a while and count what escapes.

    python bench/fuzz_parsers.py [TARGET ...] [--seconds 60]

Targets: board (I/O-board frame splitter, reply decoder, field listing), api1 (the
OpenRobotinoAPI 1 message reader and payload decoders), mjpeg (the MJPEG part reader),
images (JPEG and BMP decoding), mission (the mission loader: YAML text → a validated
Mission), and what comes after a mission (bench/fuzz_untrusted.py): trace (the replay
reader → the page's data), geojson (the Nav2 importer → a grid file read back), rest (the
Robotino 4 REST readers: one poll's JSON bodies) and ctl (the `gridbt ctl` answer
parser). An exception that is not one of gridbt's own errors is a
finding: the input is saved to fuzz-crash-TARGET-N.bin and the run goes on.

With atheris installed (`pip install atheris`, not a gridbt dependency) each target runs
coverage-guided under libFuzzer, starting from valid inputs; without it, a mutation loop
over the same seeds. Either way the figures printed are executions, executions per
second and findings.
"""

from __future__ import annotations

import argparse
import io
import os
import random
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

TARGETS = ("board", "api1", "mjpeg", "images", "mission", "trace", "geojson", "rest", "ctl")


class _Clock0:
    def now(self) -> float:
        return 0.0

    def sleep_until(self, t: float) -> None:
        pass


def _load() -> dict[str, tuple[Callable[[bytes], None], list[bytes]]]:
    """The targets (one input → parse it all) and their seed inputs."""
    import struct

    import cv2

    from gridbt.config.yamlfile import parse_text
    from gridbt.errors import GridbtError
    from gridbt.hw.drivers import api1, ea09
    from gridbt.hw.drivers.images import decode_image
    from gridbt.hw.drivers.mjpeg import MjpegReader
    from gridbt.hw.emulators import encode_bmp, synthetic_floor
    from gridbt.hw.emulators.ioboard import BoardModel
    from gridbt.mission.loading import mission_from_data

    reply = BoardModel().reply()
    jpeg = cv2.imencode(".jpg", synthetic_floor(64, 48))[1].tobytes()
    bmp = encode_bmp(synthetic_floor(16, 12))

    def board(data: bytes) -> None:
        parser = ea09.FrameParser(ea09.REPLY_LEN)
        try:
            for i in range(0, len(data), 17):
                for frame in parser.feed(data[i:i + 17]):
                    ea09.decode_reply(frame)
                    ea09.describe_reply(frame)
            ea09.decode_reply(data[:101])
            ea09.decode_request(data[:47])
        except GridbtError:
            pass

    def api1_target(data: bytes) -> None:
        reader = api1.MessageReader()
        try:
            for i in range(0, len(data), 29):
                for msg_id, payload in reader.feed(data[i:i + 29]):
                    if msg_id == api1.IOSTATUS:
                        api1.decode_iostatus(payload)
                    elif msg_id == api1.INFO:
                        api1.decode_info(payload)
        except GridbtError:
            pass

    def mjpeg(data: bytes) -> None:
        reader = MjpegReader(io.BufferedReader(io.BytesIO(data)), "b", chunk=61)
        try:
            for _ in range(8):
                reader.next_part(_Clock0())
        except GridbtError:
            pass

    def images(data: bytes) -> None:
        kind = "jpeg" if data[:1] != b"B" else "bmp"
        try:
            decode_image(data, kind)
        except GridbtError:
            pass

    missions = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "missions")
    source = Path(missions) / "lab_a_to_i.yaml"

    def mission(data: bytes) -> None:
        try:
            loaded = parse_text(data.decode("utf-8", "replace"), "fuzz")
            if isinstance(loaded, dict):
                mission_from_data(loaded, source)
        except GridbtError:
            pass

    mission_seeds = [open(os.path.join(missions, f), "rb").read() for f in
                     ("lab_a_to_i.yaml", "lab_obstacle_dg.yaml", "floor10x10_obstacles.yaml")]
    mission_seeds.append(b"name: m\ngrid: {nodes: {A: [0, 0], B: [0, 1000]}, edges: "
                         b"[[A, B, 1, {both: true}]]}\nstart: {node: A, heading: N}\n"
                         b"goal: {node: B, heading: 90}\nsim: {seed: 3, faults: "
                         b"{camera_covered: [[1, 2]]}}\nguards: {battery_min_v: 23}\n"
                         b"a: &x [1, 2]\nvision: {rows: *x}\n")
    status = struct.pack("<BHH", 1, 141, 55) + reply + bytes(39)
    info = struct.pack("<BH", 6, 2001) + b"firmware: 670".ljust(2001, b"\0")
    part = b"--b\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n" % len(jpeg)
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from fuzz_untrusted import TARGETS as UNTRUSTED

    return {
        **{name: make() for name, make in UNTRUSTED.items()},
        "board": (board, [reply, reply * 2, b"xxREC" + reply]),
        "api1": (api1_target, [info + status, status * 2]),
        "mjpeg": (mjpeg, [part + jpeg + b"\r\n" + part + jpeg + b"\r\n--b--\r\n",
                          b"--b\r\n\r\n" + jpeg + b"\r\n--b\r\n"]),
        "images": (images, [jpeg, bmp]),
        "mission": (mission, mission_seeds),
    }


def _mutate(rng: random.Random, data: bytes) -> bytes:
    out = bytearray(data)
    for _ in range(rng.randint(1, 8)):
        op = rng.random()
        if op < 0.4 and out:
            out[rng.randrange(len(out))] = rng.randrange(256)
        elif op < 0.6:
            pos = rng.randrange(len(out) + 1)
            out[pos:pos] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 16)))
        elif op < 0.8 and out:
            a = rng.randrange(len(out))
            del out[a:a + rng.randint(1, 64)]
        elif out:
            a = rng.randrange(len(out))
            out[a:a] = out[a:a + rng.randint(1, 64)]  # duplicate a run
    return bytes(out[:300000])


def run_loop(name: str, seconds: float, save: bool = True) -> tuple[int, int]:
    """A mutation loop without atheris: (executions, findings); each finding's input is
    saved to fuzz-crash-NAME-N.bin (unless `save` is False) and its exception printed."""
    target, seeds = _load()[name]
    structured = name in ("trace", "geojson", "rest", "ctl")  # JSON: mutate values too
    if structured:
        from fuzz_untrusted import json_mutation
    rng = random.Random(17)
    corpus = list(seeds)
    n = found = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pick = rng.random()
        if structured and pick < 0.6:
            data = json_mutation(rng, rng.choice(corpus))
        elif pick < 0.9:
            data = _mutate(rng, rng.choice(corpus))
        else:
            data = rng.randbytes(rng.randint(0, 400))
        n += 1
        try:
            target(data)
        except Exception as exc:  # noqa: BLE001 - a finding
            found += 1
            if save:
                with open(f"fuzz-crash-{name}-{found}.bin", "wb") as fh:
                    fh.write(data)
            print(f"{name}: {type(exc).__name__}: {exc}", file=sys.stderr)
        if len(corpus) < 200 and rng.random() < 0.01:
            corpus.append(data)
    return n, found


def run_atheris(name: str, seconds: float) -> None:
    """Coverage-guided under libFuzzer (called in a child process: atheris exits at the end)."""
    import tempfile

    import atheris

    with atheris.instrument_imports():
        targets = _load()
    target, seeds = targets[name]
    corpus = tempfile.mkdtemp(prefix=f"fuzz-{name}-")
    for i, seed in enumerate(seeds):
        with open(os.path.join(corpus, f"seed{i}"), "wb") as fh:
            fh.write(seed)
    atheris.Setup([sys.argv[0], f"-max_total_time={int(seconds)}", "-print_final_stats=1",
                   "-max_len=65536", f"-artifact_prefix=fuzz-crash-{name}-", corpus], target)
    atheris.Fuzz()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("targets", nargs="*", metavar="TARGET", help=", ".join(TARGETS))
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--loop", action="store_true", help="the mutation loop even with atheris")
    p.add_argument("--atheris-child", help=argparse.SUPPRESS)
    args = p.parse_args()
    unknown = [t for t in args.targets if t not in TARGETS]
    if unknown:
        p.error(f"unknown target {unknown[0]!r} (targets: {', '.join(TARGETS)})")
    if args.atheris_child:
        run_atheris(args.atheris_child, args.seconds)
        return 0
    try:
        import atheris  # noqa: F401
        guided = not args.loop
    except ImportError:
        guided = False
    for name in args.targets or TARGETS:
        t0 = time.monotonic()
        if guided:
            out = subprocess.run([sys.executable, __file__, "--atheris-child", name,
                                  "--seconds", str(args.seconds)], capture_output=True,
                                 text=True)
            stats = [ln for ln in out.stderr.splitlines()
                     if ln.startswith(("stat::number_of_executed_units", "stat::peak_rss_mb",
                                       "#", "==")) or "DONE" in ln or "ERROR" in ln]
            runs = next((ln.split(":")[-1].strip() for ln in stats
                         if ln.startswith("stat::number_of_executed_units")), "?")
            crashed = "ERROR" in out.stderr or out.returncode not in (0,)
            cov = next((ln.split("cov:")[1].split()[0] for ln in reversed(stats)
                        if "cov:" in ln), "?")
            verdict = "FINDINGS (see fuzz-crash-*)" if crashed else "no findings"
            print(f"{name:7s} atheris  {runs} executions in {time.monotonic() - t0:.0f} s, "
                  f"coverage {cov} edges, {verdict} (exit {out.returncode})", flush=True)
            if crashed:
                print(out.stderr[-3000:], file=sys.stderr)
        else:
            n, found = run_loop(name, args.seconds)
            dt = time.monotonic() - t0
            print(f"{name:7s} loop     {n} executions in {dt:.0f} s ({n / dt:.0f}/s), "
                  f"{found} findings", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
