"""VapixCamera and LatestFrameCamera against the VAPIX emulator on 127.0.0.1."""

from __future__ import annotations

import base64
import io
import logging
import secrets
import time

import numpy as np
import pytest

from gridbt.errors import CameraError
from gridbt.hw.drivers.images import CorruptFrame, FrameMissed, decode_image
from gridbt.hw.drivers.latest import LatestFrameCamera
from gridbt.hw.drivers.mjpeg import MjpegReader
from gridbt.hw.drivers.vapix import VapixCamera
from gridbt.hw.emulators import VapixEmulator, encode_bmp
from gridbt.hw.interfaces import Frame

PASSWORD = "pw-" + secrets.token_hex(8)


def pattern(w: int = 160, h: int = 120) -> np.ndarray:
    """An asymmetric test picture: a gradient plus a bright top-left block."""
    img = np.zeros((h, w, 3), np.uint8)
    img[..., 0] = np.linspace(0, 255, w, dtype=np.uint8)[None, :]
    img[..., 1] = np.linspace(0, 255, h, dtype=np.uint8)[:, None]
    img[:10, :20, 2] = 255
    return img


pytestmark = pytest.mark.usefixtures("no_leaked_threads")


def emulator(**kw: object) -> VapixEmulator:
    kw.setdefault("password", PASSWORD)
    kw.setdefault("frame_source", pattern)
    return VapixEmulator(**kw).start()  # type: ignore[arg-type]


def camera(emu: VapixEmulator, **kw: object) -> VapixCamera:
    kw.setdefault("user", "root")
    kw.setdefault("password", PASSWORD)
    kw.setdefault("backoff_s", 0.01)
    kw.setdefault("allow_basic", True)  # the emulator is on plain http (refusal tested below)
    return VapixCamera(emu.url, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("auth", ["basic", "digest"])
@pytest.mark.parametrize("mode", ["bmp", "jpeg", "mjpeg"])
def test_grab_each_mode_and_auth(auth: str, mode: str) -> None:
    with emulator(auth=auth) as emu, camera(emu, mode=mode) as cam:
        frames = [cam.grab() for _ in range(3)]
        assert cam.auth_scheme == auth
        assert cam.reported_size == (160, 120)
        for f in frames:
            assert f.image.shape == (120, 160, 3) and f.image.dtype == np.uint8
        assert [f.seq for f in frames] == [1, 2, 3]
        err = np.abs(frames[-1].image.astype(int) - pattern().astype(int))
        assert (err.max() == 0) if mode == "bmp" else (err.mean() < 4)
        assert any(scheme == auth for _, scheme, _ in emu.log)


@pytest.mark.parametrize("top_down", [False, True])
def test_bmp_rows_in_either_order(top_down: bool) -> None:
    with emulator(auth="none", bmp_top_down=top_down) as emu, camera(emu, mode="bmp") as cam:
        assert np.array_equal(cam.grab().image, pattern())


def test_odd_width_bmp_rows_are_padded() -> None:
    img = pattern(161, 7)
    assert np.array_equal(decode_image(encode_bmp(img), "bmp"), img)
    assert np.array_equal(decode_image(encode_bmp(img, top_down=True), "bmp"), img)


def test_session_is_kept_alive() -> None:
    with emulator(auth="digest") as emu, camera(emu) as cam:
        for _ in range(10):
            cam.grab()
        assert emu.connections == 1
        challenges = [p for p, scheme, status in emu.log if status == "401"]
        # 401s only while opening (negotiation, then requests' digest handshake); the
        # nonce is reused for every grab after that
        assert challenges and all("imagesize" in p for p in challenges)


def test_mjpeg_without_content_length() -> None:
    with emulator(auth="digest", mjpeg_content_length=False) as emu, \
            camera(emu, mode="mjpeg", fps=30) as cam:
        frames = [cam.grab() for _ in range(4)]
        assert all(f.image.shape == (120, 160, 3) for f in frames)
        assert np.abs(frames[-1].image.astype(int) - pattern().astype(int)).mean() < 4


def part(body: bytes, boundary: bytes = b"--myboundary", length: bool = True) -> bytes:
    head = boundary + b"\r\nContent-Type: image/jpeg\r\n"
    if length:
        head += b"Content-Length: %d\r\n" % len(body)
    return head + b"\r\n" + body + b"\r\n"


class Clock0:
    def now(self) -> float:
        return 0.0

    def sleep_until(self, t: float) -> None:
        pass


@pytest.mark.parametrize("boundary,written", [
    ("myboundary", b"--myboundary"),
    ("--myboundary", b"--myboundary"),  # some cameras put the dashes in the header
])
@pytest.mark.parametrize("length", [True, False])
def test_mjpeg_reader_parts(boundary: str, written: bytes, length: bool) -> None:
    # bodies that contain CRLF and look a little like boundaries must survive
    bodies = [b"\xff\xd8abc\r\n--my\xff\xd9", b"\xff\xd8" + bytes(range(256)) * 40 + b"\xff\xd9"]
    stream = io.BytesIO(b"\r\n".join([]) + b"".join(part(b, written, length) for b in bodies)
                        + written + b"--\r\n")
    reader = MjpegReader(stream, boundary, chunk=7)
    got = [reader.next_part(Clock0())[2] for _ in bodies]
    assert got == bodies
    with pytest.raises(FrameMissed, match="ended the MJPEG stream"):
        reader.next_part(Clock0())


def test_param_cgi_fallback_on_old_firmware() -> None:
    with emulator(imagesize=False) as emu, camera(emu) as cam:
        assert cam.reported_size == (160, 120)
        assert cam.grab().image.shape == (120, 160, 3)
    with emulator(imagesize=False, resolutions=("640x480", "320x240")) as emu:
        with pytest.raises(CameraError, match="does not offer 160x120 .offers 640x480, 320x240"):
            camera(emu)


def test_resolution_mismatch_is_refused_on_open() -> None:
    with emulator(force_size=(320, 240)) as emu:
        with pytest.raises(CameraError, match="delivers 320x240 when asked for 160x120"):
            camera(emu)


def test_unsupported_resolution_error_body() -> None:
    with emulator(resolutions=("640x480",)) as emu:
        with pytest.raises(CameraError, match="cannot deliver 160x120: # Error"):
            camera(emu)


def test_wrong_password_is_refused() -> None:
    for auth in ("basic", "digest"):
        with emulator(auth=auth) as emu:
            with pytest.raises(CameraError, match="refused the credentials for user 'root'"):
                camera(emu, password="wrong")


def test_forbidden_is_refused() -> None:
    with emulator(auth="basic", forbid=True) as emu:
        with pytest.raises(CameraError, match=r"refused the credentials .*HTTP 403"):
            camera(emu, password="wrong")


def test_missing_password_names_the_variable() -> None:
    with emulator(auth="digest") as emu:
        with pytest.raises(CameraError, match="asks for credentials .Digest.; set "
                           "hardware.camera.user and the environment variable CAM_PW"):
            camera(emu, password=None, password_env="CAM_PW")


def test_server_error_is_retried_then_reported() -> None:
    with emulator() as emu, camera(emu, mode="bmp", retries=2) as cam:
        emu.fail_next(500, 2)
        assert cam.grab().image.shape == (120, 160, 3)
        emu.fail_next(500, 3)
        with pytest.raises(CameraError, match="image.bmp failed after 3 attempts: HTTP 500"):
            cam.grab()


def test_not_found_is_not_retried() -> None:
    with emulator() as emu, camera(emu, mode="bmp") as cam:
        emu.fail_next(404, 1)
        with pytest.raises(CameraError, match="answered /axis-cgi/bitmap/image.bmp with HTTP 404"):
            cam.grab()
        assert cam.grab().seq == 1


def test_error_body_and_wrong_type() -> None:
    with emulator() as emu, camera(emu, mode="jpeg") as cam:
        emu.error_body_next()
        with pytest.raises(CameraError, match="with an error: # Error: image not available"):
            cam.grab()
        emu.wrong_type_next()
        with pytest.raises(CameraError, match="sent text/html for .*expected image/jpeg"):
            cam.grab()


@pytest.mark.parametrize("mode", ["bmp", "jpeg", "mjpeg"])
def test_corrupt_images(mode: str) -> None:
    with emulator() as emu, camera(emu, mode=mode, retries=1) as cam:
        emu.corrupt_next(1)
        assert cam.grab().image.shape == (120, 160, 3)  # one retry heals a single bad image
        emu.corrupt_next(5)
        with pytest.raises(CorruptFrame, match="corrupt JPEG|truncated BMP"):
            cam.grab()


@pytest.mark.hil  # asserts on wall time
def test_timeout_with_backoff() -> None:
    with emulator(latency_s=0.4) as emu:
        # a snapshot camera: each attempt is one request (a stream's timeouts are its own)
        cam = camera(emu, mode="jpeg", read_timeout_s=0.1, retries=2, backoff_s=0.05)
        try:
            t0 = time.monotonic()
            with pytest.raises(CameraError, match=r"failed after 3 attempts: no answer within"):
                cam.grab()
            elapsed = time.monotonic() - t0
            assert 0.3 + 0.05 + 0.1 <= elapsed < 1.5  # 3 timeouts + backoff 0.05 + 0.1
        finally:
            cam.close()


def test_connection_refused() -> None:
    emu = emulator()
    url = emu.url
    emu.close()
    with pytest.raises(CameraError, match="failed after 2 attempts: cannot connect"):
        VapixCamera(url, retries=1, backoff_s=0.01)


@pytest.mark.hil  # asserts on wall time
def test_frames_carry_the_request_time() -> None:
    # a snapshot is stamped with its request (a stream's frames with their arrival)
    with emulator(latency_s=0.1) as emu, camera(emu, mode="jpeg") as cam:
        t0 = time.monotonic()
        f = cam.grab()
        assert t0 <= f.stamp < t0 + 0.05
        assert cam.last_latency_s >= 0.1


def test_password_never_appears(caplog: pytest.LogCaptureFixture,
                                capsys: pytest.CaptureFixture[str]) -> None:
    caplog.set_level(logging.DEBUG)
    basic = base64.b64encode(f"root:{PASSWORD}".encode()).decode()
    texts = []
    for auth in ("basic", "digest"):
        with emulator(auth=auth) as emu:
            cam = camera(emu, password_env="CAM_PW")
            texts += [repr(cam), repr(vars(cam)), str(vars(cam))]
            cam.grab()
            cam.close()
            try:
                camera(emu, password=PASSWORD + "x")
            except CameraError as exc:
                texts.append(str(exc))
    out = capsys.readouterr()
    blob = "\n".join(texts + [caplog.text, out.out, out.err])
    assert "urllib3" in caplog.text or "127.0.0.1" in caplog.text  # logging was on
    assert PASSWORD not in blob and basic not in blob
    assert "password=***" in texts[0]


@pytest.mark.hil  # asserts on wall time
def test_latest_frame_does_not_block() -> None:
    with emulator(latency_s=0.15) as emu:
        latest = LatestFrameCamera(camera(emu, mode="bmp"), first_timeout_s=2.0)
        try:
            first = latest.grab()  # waits for frame one
            assert isinstance(first, Frame)
            times = []
            for _ in range(20):
                t0 = time.monotonic()
                latest.grab()
                times.append(time.monotonic() - t0)
                time.sleep(0.01)
            assert max(times) < 0.05  # vs 150 ms per capture
            assert latest.grab().seq > first.seq  # it kept grabbing meanwhile
        finally:
            latest.close()


def test_latest_frame_reraises_the_background_error() -> None:
    with emulator() as emu:
        latest = LatestFrameCamera(camera(emu, mode="bmp", retries=0), first_timeout_s=2.0,
                                   max_age_s=0.5)
        try:
            latest.grab()
            emu.fail_next(500, 1000)
            deadline = time.monotonic() + 2.0
            with pytest.raises(CameraError, match=r"no new frame from the camera for 0\.\d s "
                               r"\(at most 0\.5 s\) \(last: .*HTTP 500"):
                while time.monotonic() < deadline:
                    latest.grab()
                    time.sleep(0.01)
        finally:
            latest.close()


def test_latest_frame_first_timeout() -> None:
    with emulator(latency_s=1.0) as emu:
        latest = LatestFrameCamera(camera(emu), first_timeout_s=0.2)
        try:
            with pytest.raises(CameraError, match="no frame from the camera within 0.2 s"):
                latest.grab()
        finally:
            latest.close()


# ----- the stream by default; the rate argument by VAPIX version -----
def test_a_camera_with_no_mode_is_read_from_the_mjpg_stream() -> None:
    """A `hardware.camera` section without `mode` reads /axis-cgi/mjpg/video.cgi at the
    calibrated resolution and the control rate (executive.tick_hz), not snapshots."""
    from gridbt.config import schema
    from gridbt.hw.factory import open_camera
    from gridbt.hw.hardware import VapixConfig

    with emulator() as emu:
        cfg = schema.load(VapixConfig, {"driver": "vapix", "url": emu.url,
                                        "allow_basic": True}, "camera")
        assert cfg.mode == "mjpeg" and cfg.fps is None
        import os
        os.environ["GRIDBT_TEST_VAPIX_PW"] = PASSWORD
        cfg = schema.load(VapixConfig, {"driver": "vapix", "url": emu.url, "allow_basic": True,
                                        "password_env": "GRIDBT_TEST_VAPIX_PW"}, "camera")
        cam = open_camera(cfg, base=None, size=(160, 120), control_hz=20.0)
        try:
            assert cam.grab().image.shape == (120, 160, 3)
        finally:
            cam.close()
            del os.environ["GRIDBT_TEST_VAPIX_PW"]
    paths = [p for p, _, status in emu.log if status == "200"]
    streams = [p for p in paths if p.startswith("/axis-cgi/mjpg/video.cgi?")]
    assert streams and "resolution=160x120" in streams[0] and "fps=20" in streams[0]
    assert not any(p.startswith(("/axis-cgi/jpg/", "/axis-cgi/bitmap/")) for p in paths)
    assert emu.stream_rates == [20.0]


@pytest.mark.parametrize("kw,version,arg", [
    ({}, 3, "fps=12"),                                              # lists Version=3
    ({"vapix_version": 2}, 2, "req_fps=12"),                        # lists Version=2
    ({"vapix_version": 2, "version_param": False, "imagesize": False}, 2, "req_fps=12"),
    ({"version_param": False}, 3, "fps=12"),                        # imagesize.cgi: newer
])
def test_the_rate_argument_follows_the_vapix_version(kw: dict, version: int, arg: str) -> None:
    with emulator(**kw) as emu, camera(emu, mode="mjpeg", fps=12) as cam:
        cam.grab()
        assert cam.vapix_version == version
    stream = next(p for p, _, s in emu.log if s == "200" and "mjpg/video.cgi" in p)
    assert arg in stream.split("?", 1)[1].split("&")
    assert emu.stream_rates == [12.0]   # the camera understood the rate it was asked
