"""Property-based fuzzing of every parser that reads bytes from a robot or a camera: whatever
comes, only gridbt's own errors (or a value) come out. Bounded in examples and time."""

from __future__ import annotations

import io
import os
import struct
from pathlib import Path
from typing import Any

import cv2
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gridbt.errors import GridbtError
from gridbt.hw.drivers import api1, ea09
from gridbt.hw.drivers.images import decode_image
from gridbt.hw.drivers.mjpeg import MjpegReader
from gridbt.hw.emulators import encode_bmp, synthetic_floor
from tests.conftest import examples

FUZZ = settings(max_examples=examples(500), deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

_frame_like = st.builds(lambda body: b"REC" + body + b"rec", st.binary(min_size=95, max_size=95))
board_chunks = st.lists(st.one_of(st.binary(max_size=150), st.just(b"REC"), st.just(b"rec"),
                                  _frame_like), max_size=12)


@FUZZ
@given(board_chunks)
def test_board_reply_stream(chunks: list[bytes]) -> None:
    parser = ea09.FrameParser(ea09.REPLY_LEN)
    for chunk in chunks:
        for frame in parser.feed(chunk):
            reply = ea09.decode_reply(frame)
            assert len(reply.distances_m) == 9 and reply.firmware_text
            assert ea09.describe_reply(frame)[-1][2] == "tail"


@FUZZ
@given(st.binary(max_size=210))
def test_board_reply_decoder(data: bytes) -> None:
    for frame in (data, b"REC" + data[:95].ljust(95, b"\0") + b"rec"):
        try:
            ea09.decode_reply(frame)
            ea09.decode_request(frame[:47])
        except GridbtError:
            pass


_message = st.builds(
    lambda i, payload: struct.pack("<BH", i, len(payload)) + payload,
    st.sampled_from([0, 1, 2, 3, 4, 5, 6, 7, 200]),
    st.one_of(st.binary(max_size=200), st.binary(min_size=141, max_size=141),
              st.binary(min_size=2001, max_size=2001)))
api1_chunks = st.lists(st.one_of(st.binary(max_size=64), _message), max_size=8)


@FUZZ
@given(api1_chunks, st.integers(1, 64))
def test_api1_message_reader(chunks: list[bytes], split: int) -> None:
    stream = b"".join(chunks)
    reader = api1.MessageReader()
    try:
        for i in range(0, len(stream), split):
            for msg_id, payload in reader.feed(stream[i:i + split]):
                if msg_id == api1.IOSTATUS:
                    api1.decode_iostatus(payload)
                elif msg_id == api1.INFO:
                    api1.decode_info(payload)
    except GridbtError:
        pass


class Clock0:
    def now(self) -> float:
        return 0.0

    def sleep_until(self, t: float) -> None:
        pass


_JPEG = cv2.imencode(".jpg", synthetic_floor(32, 24))[1].tobytes()
_part = st.builds(
    lambda headers, body: b"--b\r\n" + headers + b"\r\n\r\n" + body + b"\r\n",
    st.one_of(st.just(b"Content-Type: image/jpeg"),
              st.builds(lambda n: b"Content-Length: " + n, st.binary(max_size=12)),
              st.binary(max_size=80)),
    st.one_of(st.just(_JPEG), st.binary(max_size=300)))
mjpeg_streams = st.lists(st.one_of(_part, st.binary(max_size=100), st.just(b"--b--\r\n")),
                         max_size=6)


@FUZZ
@given(mjpeg_streams, st.sampled_from(["b", "--b", "x"]))
def test_mjpeg_reader(parts: list[bytes], boundary: str) -> None:
    reader = MjpegReader(io.BufferedReader(io.BytesIO(b"".join(parts))), boundary, chunk=37)
    try:
        for _ in range(8):
            _, headers, body = reader.next_part(Clock0())
            assert isinstance(body, bytes) and len(headers) <= 64
    except GridbtError:
        pass


_BMP = encode_bmp(synthetic_floor(16, 12))


def _mutate(base: bytes, edits: list[tuple[int, int]], cut: int) -> bytes:
    out = bytearray(base)
    for pos, value in edits:
        out[pos % len(out)] = value
    return bytes(out[: max(0, len(out) - cut)])


@FUZZ
@given(st.sampled_from(["jpeg", "bmp"]),
       st.one_of(st.binary(max_size=400),
                 st.builds(_mutate, st.just(_JPEG), st.lists(st.tuples(
                     st.integers(0, 10**6), st.integers(0, 255)), max_size=6),
                     st.integers(0, 300)),
                 st.builds(_mutate, st.just(_BMP), st.lists(st.tuples(
                     st.integers(0, 60), st.integers(0, 255)), max_size=6),
                     st.integers(0, 100))))
def test_image_decoding(kind: str, data: bytes) -> None:
    try:
        img = decode_image(data, kind)
    except GridbtError:
        return
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype.name == "uint8"


@pytest.mark.parametrize("w,h,bits,offset", [
    (16, 2**31 - 1, 24, 54), (-16, 12, 24, 54), (2**31 - 1, 2**31 - 1, 32, 54),
    (16, 12, 0, 54), (16, 12, 24, 2**32 - 1), (0, 0, 24, 54),
])
def test_bmp_header_extremes(w: int, h: int, bits: int, offset: int) -> None:
    data = bytearray(_BMP)
    struct.pack_into("<I", data, 10, offset)
    struct.pack_into("<ii", data, 18, w, h)
    struct.pack_into("<H", data, 28, bits)
    with pytest.raises(GridbtError):
        decode_image(bytes(data), "bmp")


# ----- #29 item 11: what reaches gridbt after a mission (bench/fuzz_untrusted.py) -------------
UNTRUSTED = ("trace", "geojson", "rest", "ctl")
#: Seconds per fuzzer in the slow run. The issue asks 60 s each; 4 x 60 s is a fifth of
#: CI's 20-minute budget on 2 cores, so CI gives them 60 s together (15 s each, 25-150 k
#: executions per target); GRIDBT_FUZZ_SECONDS=60 runs the full minute each.
FUZZ_SECONDS = float(os.environ.get("GRIDBT_FUZZ_SECONDS", "15"))


def _bench_fuzz() -> Any:
    import importlib
    import sys

    bench = str(Path(__file__).resolve().parents[2] / "bench")
    if bench not in sys.path:
        sys.path.insert(0, bench)
    return importlib.import_module("fuzz_parsers")


@pytest.mark.parametrize("name", UNTRUSTED)
def test_untrusted_targets_take_their_seeds(name: str) -> None:
    """Each target runs its seeds through to the end (page data, grid file, sensor frame,
    status line) without an error: the fuzzers start from inputs that reach the checks."""
    target, seeds = _bench_fuzz()._load()[name]
    for seed in seeds:
        target(seed)


@pytest.mark.slow
@pytest.mark.parametrize("name", UNTRUSTED)
def test_untrusted_fuzzers_find_nothing(name: str, tmp_path: Path,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """The mutation loop of bench/fuzz_parsers.py (byte and JSON-value mutations) for
    FUZZ_SECONDS: no exception but gridbt's own (0 crash signatures)."""
    monkeypatch.chdir(tmp_path)  # where a finding's input would be saved
    runs, found = _bench_fuzz().run_loop(name, FUZZ_SECONDS)
    print(f"{name}: {runs} executions in {FUZZ_SECONDS:g} s, {found} findings")
    assert runs > 1000
    assert found == 0, sorted(p.name for p in tmp_path.glob("fuzz-crash-*"))
