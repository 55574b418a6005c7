"""`gridbt hw check` and `gridbt hw emulate` against the emulators (loopback and pty only)."""

from __future__ import annotations

import json
import logging
import os
import re
import secrets
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import pytest

from gridbt import cli
from gridbt.hw.emulators import Ea09Emulator, VapixEmulator

ROOT = Path(__file__).resolve().parent.parent
LAB = str(ROOT / "missions" / "lab_a_to_i.yaml")
ENV = "GRIDBT_TEST_HW_PASSWORD"


@pytest.fixture
def rig(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[Ea09Emulator, VapixEmulator, str]]:
    password = "cli-" + secrets.token_hex(8)
    monkeypatch.setenv(ENV, password)
    before = set(threading.enumerate())
    with Ea09Emulator(distances_m=[0.1, 0.2, 0.3, 0.4, 0.41, 0.05, 0.15, 0.25, 0.35]) as board, \
            VapixEmulator(password=password) as camera:
        yield board, camera, password
    end = time.monotonic() + 3.0
    while time.monotonic() < end and not set(threading.enumerate()) <= before:
        time.sleep(0.02)
    assert set(threading.enumerate()) <= before, "threads leaked"


def check_args(board: Ea09Emulator, camera: VapixEmulator, save: Path, *extra: str) -> list[str]:
    return ["hw", "check", LAB, "--port", board.port, "--camera-url", camera.url,
            "--password-env", ENV, "--frames", "5", "--save", str(save), *extra]


def test_check_prints_everything_and_saves_a_frame(
        rig: tuple[Ea09Emulator, VapixEmulator, str], tmp_path: Path,
        capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture) -> None:
    board, camera, password = rig
    caplog.set_level(logging.DEBUG)
    save = tmp_path / "frame.png"
    assert cli.main(check_args(board, camera, save)) == 0
    out = capsys.readouterr()
    assert f"I/O board  {board.port}  firmware 1.2.3  battery 23.99 V" in out.out
    assert "bumper open" in out.out
    dist = re.search(r"distances  ((?:\d\.\d{3} ){9})m", out.out)
    assert dist, out.out
    assert [float(v) for v in dist.group(1).split()] == pytest.approx(
        [0.1, 0.2, 0.3, 0.4, 0.41, 0.05, 0.15, 0.25, 0.35], abs=0.005)
    m = re.search(r"camera     (\S+)  160x120 bmp \(digest auth\)  5 frames: latency median "
                  r"(\d+) ms, max (\d+) ms", out.out)
    assert m and m.group(1) == camera.url, out.out
    assert int(m.group(2)) <= int(m.group(3))
    assert cv2.imread(str(save)).shape == (120, 160, 3)
    assert password not in out.out + out.err + caplog.text


def test_check_json(rig: tuple[Ea09Emulator, VapixEmulator, str], tmp_path: Path,
                    capsys: pytest.CaptureFixture[str]) -> None:
    board, camera, password = rig
    board.bumper = True
    assert cli.main(check_args(board, camera, tmp_path / "f.png", "--json")) == 0
    out = capsys.readouterr().out
    data = json.loads(out)
    assert data["ok"] and data["failed"] == []
    assert data["base"]["bumper"] is True and data["base"]["firmware"] == "1.2.3"
    assert len(data["base"]["distances_m"]) == 9
    assert data["camera"]["resolution"] == "160x120" and data["camera"]["frames"] == 5
    assert data["camera"]["latency_max_ms"] >= data["camera"]["latency_median_ms"]
    assert password not in out


def test_check_fails_on_a_silent_board(rig: tuple[Ea09Emulator, VapixEmulator, str],
                                       tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    board, camera, _ = rig
    board.silent = True
    assert cli.main(check_args(board, camera, tmp_path / "f.png")) == 1
    out = capsys.readouterr()
    assert f"FAILED: I/O board not responding on {board.port} for 500 ms" in out.out
    assert "160x120" in out.out  # the camera was still checked
    assert "failed: I/O board" in out.err and "camera" not in out.err
    assert "Traceback" not in out.err


def test_check_fails_on_refused_credentials(rig: tuple[Ea09Emulator, VapixEmulator, str],
                                            tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    board, camera, password = rig
    monkeypatch.setenv(ENV, password + "-wrong")
    assert cli.main(check_args(board, camera, tmp_path / "f.png")) == 1
    out = capsys.readouterr()
    assert "camera at 127.0.0.1" in out.out and "refused the credentials for user 'root'" \
        in out.out
    assert "failed: camera" in out.err
    assert password not in out.out + out.err


def test_check_missing_port(rig: tuple[Ea09Emulator, VapixEmulator, str], tmp_path: Path,
                            capsys: pytest.CaptureFixture[str]) -> None:
    _, camera, _ = rig
    args = ["hw", "check", LAB, "--port", "/dev/nonexistent-gridbt", "--camera-url", camera.url,
            "--password-env", ENV, "--save", str(tmp_path / "f.png")]
    assert cli.main(args) == 1
    assert "cannot open the I/O board port /dev/nonexistent-gridbt" in capsys.readouterr().out


@pytest.mark.parametrize("extra,message", [
    (["--set", "hardware.camera.resolution=320x240"], "does not match the calibration"),
    (["--frames", "0"], "--frames"),
    (["--camera-url", "http://root:pw@127.0.0.1"], "no credentials in the URL"),
    (["--set", "hardware.camera.mode=png"], "hardware.camera.mode"),
])
def test_check_bad_input_exits_2(extra: list[str], message: str,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["hw", "check", LAB, "--port", "/dev/nonexistent-gridbt", *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_emulate_then_check_against_it(tmp_path: Path) -> None:
    password = "emu-" + secrets.token_hex(8)
    env = {**os.environ, ENV: password, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "gridbt", "hw", "emulate", LAB, "--password-env", ENV,
         "--duration", "60", "--latency-ms", "50"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)
    try:
        lines = []
        assert proc.stdout is not None
        while not any(line.startswith("stopping after") for line in lines):
            line = proc.stdout.readline()
            assert line, f"emulate ended early: {proc.stderr.read() if proc.stderr else ''}"
            lines.append(line)
        text = "".join(lines)
        port = re.search(r"EA09 board  (\S+)", text).group(1)
        url = re.search(r"camera      (http://127\.0\.0\.1:\d+)  \(Digest auth", text).group(1)
        assert f"--set hardware.base.port={port} --set hardware.camera.url={url}" in text
        assert password not in text
        out = subprocess.run(
            [sys.executable, "-m", "gridbt", "hw", "check", LAB, "--port", port, "--camera-url",
             url, "--password-env", ENV, "--frames", "3", "--save", str(tmp_path / "f.png")],
            capture_output=True, text=True, env=env, timeout=60)
        assert out.returncode == 0, out.stdout + out.stderr
        assert "latency median" in out.stdout and password not in out.stdout + out.stderr
    finally:
        proc.send_signal(signal.SIGINT)
        rest, err = proc.communicate(timeout=15)
    assert proc.returncode == 0, err
    assert re.search(r"served \d+ board requests and \d+ camera frames", rest)
