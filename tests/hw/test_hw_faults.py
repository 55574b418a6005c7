"""Adapters never die silently, never leak a secret, and hold against malformed camera data."""

from __future__ import annotations

import io
import math
import re
import struct
import threading
import time
from collections.abc import Iterator

import cv2
import numpy as np
import pytest

from gridbt.cli import main as cli
from gridbt.errors import BaseError, CameraError
from gridbt.hw.drivers import ea09
from gridbt.hw.drivers.api1 import Api1Base
from gridbt.hw.drivers.auth import challenges, redact_url
from gridbt.hw.drivers.ea09_serial import EA09Base
from gridbt.hw.drivers.images import MAX_FRAME_BYTES, CorruptFrame, FrameMissed, decode_image
from gridbt.hw.drivers.latest import LatestFrameCamera
from gridbt.hw.drivers.mjpeg import MjpegReader
from gridbt.hw.drivers.rest import RestBase, RestCamera
from gridbt.hw.drivers.vapix import VapixCamera
from gridbt.hw.emulators import (
    Api1Emulator,
    Ea09Emulator,
    RestEmulator,
    VapixEmulator,
    encode_bmp,
    synthetic_floor,
)
from tests.conftest import mission_path, wait_for

pytestmark = pytest.mark.usefixtures("no_leaked_threads")
PASSWORD = "hunter2-" + "x" * 6


@pytest.fixture(params=["ea09", pytest.param("api1", marks=pytest.mark.slow), "rest"])
def base(request: pytest.FixtureRequest) -> Iterator[tuple[object, object]]:
    """A real adapter on its emulator: (base, emulator); api1 shares ea09's BoardBase, so
    it runs with the slow tests."""
    if request.param == "ea09":
        with Ea09Emulator() as emu, EA09Base(emu.port) as b:
            yield b, emu
    elif request.param == "api1":
        with Api1Emulator() as emu, Api1Base("127.0.0.1", emu.port) as b:
            yield b, emu
    else:
        with RestEmulator() as emu, RestBase(emu.url) as b:
            yield b, emu


# ----- set-points -----
BAD_SET_POINTS = [
    ((math.nan, 0.0, 0.0), "not finite"), ((0.0, math.inf, 0.0), "not finite"),
    ((0.0, 0.0, -math.inf), "not finite"), ((1e9, 0.0, 0.0), "out of range"),
    ((8000.0, 8000.0, 0.0), "out of range"), ((0.0, 0.0, 4000.0), "out of range"),
    (("1", 0.0, 0.0), "not finite"), ((True, 0.0, 0.0), "not finite"),
]


def test_bad_set_points_are_refused_and_the_base_stays_healthy(
        base: tuple[object, object]) -> None:
    b, _ = base
    link = re.escape(b.link)  # type: ignore[attr-defined]
    for values, why in BAD_SET_POINTS:
        b.set_velocity(100.0, 0.0, 0.0)  # type: ignore[attr-defined]
        with pytest.raises(BaseError, match=f"{link}: velocity set-point .* refused: {why}"):
            b.set_velocity(*values)  # type: ignore[attr-defined]
    with pytest.raises(BaseError, match="motor set-point .* refused"):
        b.set_motor_rpm(1e6, 0.0, 0.0)  # type: ignore[attr-defined]
    time.sleep(0.1)
    b.read()  # type: ignore[attr-defined]  # the exchange goes on
    b.stop()  # type: ignore[attr-defined]


def test_the_simulated_base_refuses_them_too() -> None:
    from gridbt.hw.sim.simulator import Simulator

    sim = Simulator()
    for values, why in BAD_SET_POINTS:
        with pytest.raises(BaseError, match=f"sim base: velocity set-point .* refused: {why}"):
            sim.base.set_velocity(*values)  # type: ignore[arg-type]
    sim.base.set_velocity(100.0, 0.0, 0.0)


def test_the_codec_refuses_a_non_finite_speed() -> None:
    with pytest.raises(ValueError, match="not a finite number"):
        ea09.encode_request((math.nan, 0.0, 0.0))


# ----- background threads -----
def test_a_dying_exchange_thread_is_latched(base: tuple[object, object],
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    b, _ = base

    def boom(*args: object) -> None:
        raise RuntimeError("simulated bug")

    monkeypatch.setattr(b, "_post_velocity" if isinstance(b, RestBase) else "_exchange", boom)
    assert wait_for(lambda: not b._thread.is_alive())  # type: ignore[attr-defined]
    with pytest.raises(BaseError, match="failed: RuntimeError: simulated bug"):
        b.read()  # type: ignore[attr-defined]
    with pytest.raises(BaseError, match="simulated bug"):
        b.set_velocity(10.0, 0.0, 0.0)  # type: ignore[attr-defined]


def test_silence_ends_the_rest_poll_but_not_the_board_exchange(
        base: tuple[object, object]) -> None:
    """After a silence latch the board links keep sending zero requests (their thread goes
    on); the REST poll thread ends (the robot stops by itself without posts)."""
    b, emu = base
    try:
        emu.silent = True  # type: ignore[attr-defined]
        assert wait_for(lambda: b._error is not None)  # type: ignore[attr-defined]
        with pytest.raises(BaseError, match="500 ms"):
            b.read()  # type: ignore[attr-defined]
        thread = b._thread  # type: ignore[attr-defined]
        if isinstance(b, RestBase):
            assert wait_for(lambda: not thread.is_alive())
        else:
            time.sleep(5 * b.cycle_s + 0.1)  # type: ignore[attr-defined]
            assert thread.is_alive()
    finally:
        emu.silent = False  # type: ignore[attr-defined]


@pytest.mark.hil  # asserts on wall time
def test_a_stalled_exchange_is_an_error_not_a_stale_reading(
        base: tuple[object, object], monkeypatch: pytest.MonkeyPatch) -> None:
    b, _ = base
    release = threading.Event()

    def hang(*args: object) -> None:
        release.wait(5.0)

    try:
        monkeypatch.setattr(b, "_post_velocity" if isinstance(b, RestBase) else "_exchange", hang)
        t0 = time.monotonic()
        with pytest.raises(BaseError, match=r"newest reading is \d+ ms old .*stalled"):
            while time.monotonic() - t0 < 3.0:
                b.read()  # type: ignore[attr-defined]
                time.sleep(0.01)
        assert time.monotonic() - t0 <= b.max_age_s + 0.15  # type: ignore[attr-defined]
    finally:
        release.set()


def test_a_dying_grabber_is_reraised() -> None:
    class Broken:
        def grab(self) -> None:
            raise RuntimeError("grabber bug")

        def close(self) -> None:
            pass

    latest = LatestFrameCamera(Broken(), first_timeout_s=1.0)
    try:
        for _ in range(2):
            with pytest.raises(RuntimeError, match="grabber bug"):
                latest.grab()
    finally:
        latest.close()


# ----- a total deadline per frame -----
@pytest.mark.hil  # asserts on wall time
@pytest.mark.parametrize("mode", [pytest.param("bmp", marks=pytest.mark.slow), "jpeg",
                                  pytest.param("mjpeg", marks=pytest.mark.slow)])
def test_a_trickling_camera_fails_within_the_frame_deadline(mode: str) -> None:
    with VapixEmulator(auth="none") as emu:
        cam = VapixCamera(emu.url, mode=mode, frame_timeout_s=0.6, retries=5, backoff_s=0.05)
        try:
            assert cam.grab().image.shape == (120, 160, 3)
            emu.trickle_s = 0.05
            t0 = time.monotonic()
            with pytest.raises(FrameMissed, match="deadline|within"):
                cam.grab()
            assert time.monotonic() - t0 < 0.6 + 0.1
        finally:
            emu.trickle_s = 0.0
            cam.close()


@pytest.mark.hil  # asserts on wall time
def test_a_trickling_robot_camera_fails_within_the_frame_deadline() -> None:
    with RestEmulator() as emu, RestCamera(emu.url, size=(160, 120), timeout_s=0.5) as cam:
        emu.trickle_s = 0.05
        t0 = time.monotonic()
        with pytest.raises(FrameMissed):
            cam.grab()
        assert time.monotonic() - t0 < 0.5 + 0.1
        emu.trickle_s = 0.0


@pytest.mark.hil  # asserts on wall time
def test_latest_frame_ages_out_on_a_trickling_camera() -> None:
    with VapixEmulator(auth="none") as emu:
        cam = VapixCamera(emu.url, frame_timeout_s=0.5)
        latest = LatestFrameCamera(cam, first_timeout_s=2.0, max_age_s=0.5)
        try:
            first = latest.grab()
            emu.trickle_s = 0.05
            t0 = time.monotonic()
            with pytest.raises(CameraError, match=r"no new frame from the camera for 0\.\d s"):
                while time.monotonic() - t0 < 3.0:
                    assert latest.grab().stamp >= first.stamp
                    time.sleep(0.01)
            assert time.monotonic() - t0 < 0.5 + 0.3 + 0.05  # max age + one frame + a tick
        finally:
            emu.trickle_s = 0.0
            latest.close()


# ----- frames that do not decode whole -----
@pytest.mark.parametrize("mode", [pytest.param("bmp", marks=pytest.mark.slow), "jpeg",
                                  pytest.param("mjpeg", marks=pytest.mark.slow)])
def test_spliced_frames_are_rejected_counted_and_the_last_good_one_kept(mode: str) -> None:
    with VapixEmulator(auth="none") as emu:
        cam = VapixCamera(emu.url, mode=mode, retries=0)
        latest = LatestFrameCamera(cam, first_timeout_s=2.0, max_age_s=2.0)
        try:
            good = latest.grab()
            emu.corrupt_next(4, how="splice")
            assert wait_for(lambda: latest.corrupt >= 4, 3.0)
            assert latest.grab().seq >= good.seq  # still a good frame, never a spliced one
            assert cam.corrupt_frames >= 4
            assert wait_for(lambda: latest.grab().seq > good.seq, 2.0)
        finally:
            latest.close()


def test_spliced_robot_frames_are_rejected() -> None:
    with RestEmulator() as emu, RestCamera(emu.url, size=(160, 120), retries=1) as cam:
        emu.corrupt_next(1)
        assert cam.grab().image.shape == (120, 160, 3)  # the retry is whole
        assert cam.corrupt_frames == 1
        emu.corrupt_next(5)
        with pytest.raises(CorruptFrame, match="corrupt JPEG"):
            cam.grab()


def jpeg() -> bytes:
    ok, buf = cv2.imencode(".jpg", synthetic_floor(160, 120), [cv2.IMWRITE_JPEG_QUALITY, 90])
    return buf.tobytes()


def test_decode_image_checks_before_decoding() -> None:
    j = jpeg()
    assert decode_image(j, "jpeg", (160, 120)).shape == (120, 160, 3)
    with pytest.raises(CorruptFrame, match="premature end"):
        decode_image(j[: len(j) // 2] + b"\xff\xd9", "jpeg")  # intact start and end markers
    with pytest.raises(CameraError, match="sent a 160x120 image, expected 320x240"):
        decode_image(j, "jpeg", (320, 240))
    bmp = bytearray(encode_bmp(synthetic_floor(160, 120)))
    assert decode_image(bytes(bmp), "bmp").shape == (120, 160, 3)
    absurd = bytearray(bmp)
    struct.pack_into("<i", absurd, 22, 2_000_000_000)  # height: what crashed OpenCV
    with pytest.raises(CorruptFrame, match=r"header says 160x2000000000 pixels"):
        decode_image(bytes(absurd), "bmp")
    struct.pack_into("<i", absurd, 22, -120)
    assert decode_image(bytes(absurd), "bmp").shape == (120, 160, 3)  # top-down rows
    eight = bytearray(bmp)
    struct.pack_into("<H", eight, 28, 8)
    with pytest.raises(CameraError, match="unsupported BMP .8 bits per pixel"):
        decode_image(bytes(eight), "bmp")
    with pytest.raises(CorruptFrame, match="truncated BMP"):
        decode_image(bytes(bmp[:-100]), "bmp")


# ----- MJPEG parts -----
class Clock0:
    def now(self) -> float:
        return 0.0

    def sleep_until(self, t: float) -> None:
        pass


def test_mjpeg_announced_huge_part_is_refused_before_reading() -> None:
    stream = io.BytesIO(b"--b\r\nContent-Type: image/jpeg\r\nContent-Length: 536870912\r\n\r\n")
    with pytest.raises(FrameMissed, match="announces 536870912 bytes, more than the 16 MiB"):
        MjpegReader(stream, "b").next_part(Clock0())


@pytest.mark.parametrize("header,message", [
    (b"Content-Length: twelve", "malformed Content-Length 'twelve'"),
    (b"Content-Length: -5", "malformed Content-Length '-5'"),
    ("Content-Length: 2\u00b914".encode("latin-1", "replace"), "malformed Content-Length"),
    ("Content-Length: \u00b2913".encode("latin-1"), "malformed Content-Length"),  # found by fuzzing
    (b"Content-Length: " + b"9" * 400, "malformed Content-Length"),
    (b"no colon here", "malformed MJPEG part header"),
    (b"X: " + b"a" * 10000, "header line longer than 8192 bytes"),
])
def test_mjpeg_malformed_headers_are_clear_errors(header: bytes, message: str) -> None:
    stream = io.BytesIO(b"--b\r\n" + header + b"\r\n\r\n" + jpeg() + b"\r\n--b\r\n")
    with pytest.raises(FrameMissed, match=message):
        MjpegReader(stream, "b").next_part(Clock0())


def test_mjpeg_part_without_length_is_capped_the_same() -> None:
    class Endless:
        def __init__(self) -> None:
            self.sent = 0

        def read1(self, n: int) -> bytes:
            self.sent += 1 << 20
            return b"\x00" * (1 << 20)

    raw = Endless()
    with pytest.raises(FrameMissed, match="larger than 16 MiB without a boundary"):
        MjpegReader(io.BufferedReader(io.BytesIO(b"--b\r\n\r\n")), "b")  # a stream is fine
        reader = MjpegReader(raw, "b")
        reader._buf += b"--b\r\n\r\n"
        reader.next_part(Clock0())
    assert raw.sent <= MAX_FRAME_BYTES + 2 * (1 << 20)


@pytest.mark.hil  # asserts on wall time
def test_mjpeg_trickle_misses_the_deadline() -> None:
    class Trickle:
        def read1(self, n: int) -> bytes:
            time.sleep(0.01)
            return b"x"

    reader = MjpegReader(Trickle(), "b")
    t0 = time.monotonic()
    with pytest.raises(FrameMissed, match="deadline"):
        reader.next_part(Clock0(), deadline=time.monotonic() + 0.2)
    assert time.monotonic() - t0 < 0.3


# ----- authentication and secrets -----
def test_challenges_are_split_whatever_the_order() -> None:
    got = challenges('Basic realm="a, b", Digest realm="c", nonce="n,1", qop="auth"')
    assert got == {"basic": 'realm="a, b"', "digest": 'realm="c", nonce="n,1", qop="auth"'}
    assert set(challenges('Digest realm="c", nonce="n", Basic realm="x"')) == {"digest", "basic"}
    assert challenges("Negotiate") == {"negotiate": ""}


@pytest.mark.parametrize("auth", ["basic+digest", "basic,digest"])
def test_digest_is_taken_when_basic_is_offered_first(auth: str) -> None:
    with VapixEmulator(auth=auth, password=PASSWORD) as emu:
        with VapixCamera(emu.url, user="root", password=PASSWORD) as cam:
            cam.grab()
            assert cam.auth_scheme == "digest"
        assert emu.schemes_sent and set(emu.schemes_sent) == {"digest"}  # never Basic


def test_basic_over_plain_http_needs_allow_basic() -> None:
    with VapixEmulator(auth="basic", password=PASSWORD) as emu:
        with pytest.raises(CameraError, match="offers only Basic authentication, which over "
                           "plain http sends the password readable.*allow_basic: true"):
            VapixCamera(emu.url, user="root", password=PASSWORD)
        assert emu.schemes_sent == []  # the password never went out
        with VapixCamera(emu.url, user="root", password=PASSWORD, allow_basic=True) as cam:
            assert cam.grab().image.shape == (120, 160, 3)
        assert set(emu.schemes_sent) == {"basic"}


def test_urls_are_shown_without_their_userinfo(capsys: pytest.CaptureFixture[str]) -> None:
    assert redact_url("ftp://root:hunter2@cam:21/x") == "ftp://***@cam:21/x"
    for url in ("ftp://root:hunter2@192.0.2.1", "http://root:hunter2@127.0.0.1:abc",
                "http://root:hunter2@127.0.0.1"):
        with pytest.raises(CameraError) as info:
            VapixCamera(url)
        assert "hunter2" not in str(info.value) and "root:" not in str(info.value)
    mission = mission_path("lab_robotino_serial")
    for url in ("ftp://root:hunter2@127.0.0.1", "http://root:hunter2@127.0.0.1:x"):
        assert cli.main(["hw", "check", mission, "--port", "/dev/null", "--camera-url",
                         url]) == 2
        err = capsys.readouterr().err
        assert "hunter2" not in err and len(err.strip().splitlines()) == 1


# ----- emulator faults the fault matrix drives -----
@pytest.mark.hil  # asserts on wall time
def test_serial_garbage_replies_end_in_a_named_error() -> None:
    with Ea09Emulator() as emu, EA09Base(emu.port, silent_ms=300) as b:
        emu.garbage_replies = True
        t0 = time.monotonic()
        with pytest.raises(BaseError, match=r"not responding on .* for 300 ms .*bytes in all"):
            while time.monotonic() - t0 < 2.0:
                b.read()
                time.sleep(0.01)
        assert time.monotonic() - t0 < 0.3 + 0.1


def test_api1_garbage_frames_are_counted_then_silence() -> None:
    with Api1Emulator() as emu, Api1Base("127.0.0.1", emu.port, silent_ms=300) as b:
        emu.garbage_frames = True
        with pytest.raises(BaseError, match="silent: no IOStatus for 300 ms"):
            t0 = time.monotonic()
            while time.monotonic() - t0 < 2.0:
                b.read()
                time.sleep(0.01)
        assert b.bad_frames > 3


@pytest.mark.parametrize("status,kind", [(401, CameraError), (500, FrameMissed)])
def test_camera_http_faults(status: int, kind: type[Exception]) -> None:
    with VapixEmulator(auth="digest", password=PASSWORD) as emu:
        with VapixCamera(emu.url, user="root", password=PASSWORD, retries=1,
                         backoff_s=0.01) as cam:
            emu.fail_next(status, 10)
            with pytest.raises(kind, match=f"HTTP {status}" if status == 500 else "refused"):
                cam.grab()


@pytest.mark.hil  # asserts on wall time
def test_camera_timeout_fault() -> None:
    with VapixEmulator(auth="none") as emu:
        # snapshots: a request not answered in time (the stream's timeouts: test_vapix)
        with VapixCamera(emu.url, mode="jpeg", frame_timeout_s=0.4, read_timeout_s=0.15,
                         backoff_s=0.01) as cam:
            emu.latency_s = 1.0
            t0 = time.monotonic()
            with pytest.raises(FrameMissed, match="no answer within|not answered within"):
                cam.grab()
            assert time.monotonic() - t0 < 0.4 + 0.1
            emu.latency_s = 0.0


def test_frames_are_bgr_and_the_same_as_before() -> None:
    img = synthetic_floor(160, 120)
    assert np.array_equal(decode_image(encode_bmp(img), "bmp"), img)
    assert np.abs(decode_image(jpeg(), "jpeg").astype(int) - img.astype(int)).mean() < 6
