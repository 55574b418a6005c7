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
from collections.abc import Iterator
from pathlib import Path

import cv2
import pytest

from gridbt.cli import main as cli
from gridbt.hw.emulators import (
    Api1Emulator,
    BoardModel,
    BoardState,
    Ea09Emulator,
    RestEmulator,
    VapixEmulator,
)

ROOT = Path(__file__).resolve().parents[2]
LAB = str(ROOT / "missions" / "lab_a_to_i.yaml")
SERIAL = str(ROOT / "missions" / "lab_robotino_serial.yaml")
API1 = str(ROOT / "missions" / "lab_robotino_api1.yaml")
REST = str(ROOT / "missions" / "lab_robotino4_rest.yaml")
ENV = "GRIDBT_TEST_HW_PASSWORD"
DIST = [0.1, 0.2, 0.3, 0.4, 0.41, 0.05, 0.15, 0.25, 0.35]


@pytest.fixture
def camera(monkeypatch: pytest.MonkeyPatch, no_leaked_threads: None
           ) -> Iterator[tuple[VapixEmulator, str]]:
    password = "cli-" + secrets.token_hex(8)
    monkeypatch.setenv(ENV, password)
    with VapixEmulator(password=password) as cam:
        yield cam, password


def distances_printed(out: str) -> list[float]:
    m = re.search(r"distances  ((?:\d\.\d{3} ){9})m", out)
    assert m, out
    return [float(v) for v in m.group(1).split()]


# the example missions read the mjpg stream at the control rate (executive.tick_hz 20)
CAMERA_LINE = (r"camera     vapix (\S+)  160x120 mjpeg 20 fps, VAPIX 3 \(digest auth\)  5 frames: "
               r"latency median "
               r"(\d+) ms, max (\d+) ms")


def test_check_ea09(camera: tuple[VapixEmulator, str], tmp_path: Path,
                    capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture) -> None:
    cam, password = camera
    caplog.set_level(logging.DEBUG)
    save = tmp_path / "frame.png"
    with Ea09Emulator(distances_m=DIST, battery_v=1020 / 36.10) as board:  # the idle capture
        rc = cli.main(["hw", "check", SERIAL, "--port", board.port, "--camera-url", cam.url,
                       "--password-env", ENV, "--frames", "5", "--save", str(save)])
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert f"base       ea09 {board.port}  firmware 670  battery 28.25 V" in out.out
    assert "bumper open" in out.out
    assert ("geometry   robotino2 (wheel radius 40 mm, centre to wheel 132 mm, gear 16)"
            in out.out)
    assert distances_printed(out.out) == pytest.approx(DIST, abs=0.005)
    m = re.search(CAMERA_LINE, out.out)
    assert m and m.group(1) == cam.url, out.out
    assert int(m.group(2)) <= int(m.group(3))
    assert cv2.imread(str(save)).shape == (120, 160, 3)
    assert password not in out.out + out.err + caplog.text


def test_check_ea09_board_prints_its_version(camera: tuple[VapixEmulator, str],
                                              tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    """A board replying 1.4.0 at bytes 7-9 (and code 2 in slave 0's misc in): `hw check`
    prints `firmware 1000 (EA09) 1.4.0`; --raw shows the three bytes at offset 7."""
    cam, _ = camera
    with Ea09Emulator(firmware=1000, version=(1, 4, 0)) as board:
        rc = cli.main(["hw", "check", SERIAL, "--port", board.port, "--camera-url", cam.url,
                       "--password-env", ENV, "--frames", "1", "--raw",
                       "--save", str(tmp_path / "f.png")])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert f"base       ea09 {board.port}  firmware 1000 (EA09) 1.4.0  battery" in out
    assert re.search(r"\n +7  01 04 00 +EA09 firmware version +1\.4\.0", out), out


def test_check_api1(camera: tuple[VapixEmulator, str], tmp_path: Path,
                    capsys: pytest.CaptureFixture[str]) -> None:
    cam, _ = camera
    model = BoardModel(BoardState(firmware=1000, bumper=True))
    with Api1Emulator(model, info_text="firmware: 1000") as robot:
        robot.model.state.distances_v = (1.3,) * 9
        rc = cli.main(["hw", "check", API1, "--host", "127.0.0.1", "--port", str(robot.port),
                       "--camera-url", cam.url, "--password-env", ENV, "--frames", "5",
                       "--save", str(tmp_path / "f.png")])
    out = capsys.readouterr().out
    assert rc == 0, out
    # an EA09 (code 2) writes its version at reply bytes 7-9; BoardState's default is 1.4.0
    assert (f"base       api1 127.0.0.1:{robot.port}  firmware 1000 (EA09) 1.4.0 "
            "(Info: 'firmware: 1000')  battery 23.99 V") in out
    assert "bumper PRESSED" in out
    assert distances_printed(out) == pytest.approx([0.1] * 9, abs=0.003)
    assert re.search(CAMERA_LINE, out)


def test_check_rest(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                    no_leaked_threads: None) -> None:
    with RestEmulator() as robot:
        robot.robot.distances_m = DIST
        rc = cli.main(["hw", "check", REST, "--url", robot.url, "--frames", "5", "--save",
                       str(tmp_path / "f.png"), "--json"])
    data = json.loads(capsys.readouterr().out)
    assert rc == 0 and data["ok"], data
    b, c = data["base"], data["camera"]
    assert b["driver"] == "rest" and b["battery_v"] == 24.0 and b["bumper"] is False
    assert b["geometry"] == "robotino3 (wheel radius 60 mm, centre to wheel 175 mm, gear 32)"
    # a Robotino 4's power: /data/powermanagement ext_power, num_chargers; /data/charger0
    assert b["power"]["ext_power"] is False and b["power"]["num_chargers"] == 2
    assert b["power"]["charger0"]["state"] == "idle"
    assert b["controller"]["controllerinfo"] == '{"version": "gridbt emulator 1.0"}'
    assert b["distances_m"] == pytest.approx(DIST, abs=0.005)
    assert len(b["distances_raw"]) == 9 and b["ir_units"] == "volts"
    assert c["resolution"] == "160x120" and c["frames"] == 5 and c["latency_median_ms"] >= 0


def test_check_raw_lists_fields_beside_offsets(camera: tuple[VapixEmulator, str],
                                               tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    cam, _ = camera
    with Api1Emulator() as robot:
        rc = cli.main(["hw", "check", API1, "--host", "127.0.0.1", "--port", str(robot.port),
                       "--camera-url", cam.url, "--password-env", ENV, "--frames", "1",
                       "--save", str(tmp_path / "f.png"), "--raw"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "Info (id 6): 'firmware: 670', passive 0" in out
    assert re.search(r"\+0 +37 00 +board link rate +55 Hz", out)
    assert re.search(r"\n +5  [0-9a-f]{2} +master ADC ch2 +\d+  battery voltage 23\.99 V", out)
    assert re.search(r"\n +24  80 +slave 0 misc in +0x80  velocity negative, firmware code 1 "
                     r"= 670", out)
    assert re.search(r"\n +30  0f +slave 0 digital in +0x0f  DI0-3 = 1111, bumper open", out)
    assert re.search(r"\n +98  72 65 63 +tail", out)
    # the robot's own odometry (x mm, y mm, phi °) at IOStatus +122/+126/+130
    assert re.search(r"\+122  00 00 00 00 +robot odometry x +0\.0 mm", out), out
    assert re.search(r"\+130  [0-9a-f ]{11} +robot odometry phi +-?\d+\.\d °", out), out


def test_check_raw_rest_prints_the_bodies(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          no_leaked_threads: None) -> None:
    with RestEmulator() as robot:
        rc = cli.main(["hw", "check", REST, "--url", robot.url, "--frames", "1", "--save",
                       str(tmp_path / "f.png"), "--raw"])
    out = capsys.readouterr().out
    assert rc == 0
    assert 'GET /data/bumper: {"value": false}' in out
    assert re.search(r"GET /data/odometry: \[[-0-9., ]+\]", out)
    assert "GET /data/powermanagement: {\"voltage\": 24.0" in out


@pytest.mark.slow
@pytest.mark.parametrize("sign,rc", [(-1, 0), (+1, 1)])
def test_wheels(sign: int, rc: int, capsys: pytest.CaptureFixture[str],
                no_leaked_threads: None) -> None:
    with Ea09Emulator(encoder_sign=sign) as board:
        got = cli.main(["hw", "check", SERIAL, "--port", board.port, "--camera-url",
                        "http://127.0.0.1:9", "--wheels", "--yes"])
        requests_seen = board.requests
    out = capsys.readouterr()
    assert got == rc, out.out + out.err
    lines = [ln for ln in out.out.splitlines() if ln.startswith("wheel ")]
    assert len(lines) == 3
    for i, line in enumerate(lines):
        assert line.startswith(f"wheel {i}  command +300 rpm  velocity +297 rpm (agrees)")
        assert ("position +" in line and "(agrees)" in line.split("position")[1]) == (sign < 0)
    if rc:
        assert "wheel 0 position disagrees" in out.err
    # each wheel alone: never two motors at once
    assert all(sum(1 for s in r.speed if s) <= 1 for r in requests_seen)
    assert requests_seen[-1].is_zero


@pytest.mark.hil  # asserts on wall time
def test_check_wheels_judges_each_sign(no_leaked_threads: None) -> None:
    """The same check, shorter: a board counting the other way fails the position only."""
    from gridbt.hw.check import check_wheels
    from gridbt.hw.hardware import Ea09Config

    for sign, ok in ((-1, True), (+1, False)):
        with Ea09Emulator(encoder_sign=sign) as board:
            # settle: the zero crosses the link keeper's pipe before the next wheel starts
            results = check_wheels(Ea09Config(driver="ea09", port=board.port), seconds=0.15,
                                   settle_s=0.1)
        assert [r.wheel for r in results] == [0, 1, 2]
        assert all(r.velocity_agrees for r in results)
        assert all(r.position_agrees == ok and r.ok == ok for r in results)
        assert all(r.others_rpm == 0 for r in results)


def test_wheels_stops_on_the_bumper(capsys: pytest.CaptureFixture[str],
                                    no_leaked_threads: None) -> None:
    with Ea09Emulator(bumper=True) as board:
        assert cli.main(["hw", "check", SERIAL, "--port", board.port, "--camera-url",
                         "http://127.0.0.1:9", "--wheels", "--yes"]) == 1
        assert board.requests[-1].is_zero
    assert "stopped by the bumper" in capsys.readouterr().err


def test_wheels_needs_a_confirmation(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["hw", "check", SERIAL, "--port", "/dev/null", "--camera-url",
                     "http://127.0.0.1:9", "--wheels"]) == 2
    assert "--wheels moves the robot" in capsys.readouterr().err


def test_check_fails_on_a_silent_board(camera: tuple[VapixEmulator, str], tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    cam, _ = camera
    with Ea09Emulator() as board:
        board.silent = True
        rc = cli.main(["hw", "check", SERIAL, "--port", board.port, "--camera-url", cam.url,
                       "--password-env", ENV, "--frames", "2", "--save", str(tmp_path / "f.png")])
    out = capsys.readouterr()
    assert rc == 1
    assert f"FAILED: I/O board not responding on {board.port} for 500 ms" in out.out
    assert "160x120" in out.out  # the camera was still checked
    assert "failed: robot base" in out.err and "camera" not in out.err
    assert "Traceback" not in out.err


def test_check_fails_on_refused_credentials(camera: tuple[VapixEmulator, str], tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    cam, password = camera
    monkeypatch.setenv(ENV, password + "-wrong")
    with RestEmulator() as robot:
        rc = cli.main(["hw", "check", API1, "--set", f"hardware.base={{driver: rest, url: "
                       f"'{robot.url}'}}", "--camera-url", cam.url, "--password-env", ENV,
                       "--save", str(tmp_path / "f.png")])
    out = capsys.readouterr()
    assert rc == 1
    assert "camera at 127.0.0.1" in out.out and "refused the credentials for user 'root'" \
        in out.out
    assert "failed: camera" in out.err
    assert password not in out.out + out.err


def test_check_missing_port(camera: tuple[VapixEmulator, str], tmp_path: Path,
                            capsys: pytest.CaptureFixture[str]) -> None:
    cam, _ = camera
    args = ["hw", "check", SERIAL, "--port", "/dev/nonexistent-gridbt", "--camera-url", cam.url,
            "--password-env", ENV, "--save", str(tmp_path / "f.png")]
    assert cli.main(args) == 1
    assert "cannot open the I/O board port /dev/nonexistent-gridbt" in capsys.readouterr().out


@pytest.mark.parametrize("mission,extra,message", [
    (SERIAL, ["--port", "/dev/null", "--camera-url", "http://127.0.0.1:9", "--set",
              "hardware.camera.resolution=320x240"], "does not match the calibration"),
    (SERIAL, ["--frames", "0"], "--frames"),
    (SERIAL, ["--camera-url", "http://root:pw@127.0.0.1"], "no credentials in the URL"),
    (SERIAL, ["--set", "hardware.camera.mode=png"], "hardware.camera.mode"),
    (SERIAL, [], "hardware.base.port: 'ROBOT' is a placeholder"),
    (API1, ["--camera-url", "http://127.0.0.1:9"], "hardware.base.host: 'ROBOT' is a placeholder"),
    (API1, ["--host", "127.0.0.1"], "hardware.camera.url: 'CAMERA' is a placeholder"),
    (REST, [], "hardware.base.url: 'ROBOT' is a placeholder"),
    (API1, ["--port", "eighty"], "hardware.base.port: expected a whole number"),
    (API1, ["--set", "hardware.base.driver=serial"], "hardware.base.driver: 'serial' is not one"),
    (API1, ["--set", "hardware.base={host: 127.0.0.1, port: 80}"],
     "hardware.base.driver: missing required key (one of ea09, api1, rest)"),
    (API1, ["--set", "hardware.base={driver: api1, host: 127.0.0.1}"],
     "hardware.base.port: missing required key"),
    (REST, ["--set", "hardware.base={driver: rest}"], "hardware.base.url: missing required key"),
    (LAB, [], "hardware.base: missing: name the robot link"),
    (LAB, ["--set", "hardware.base={driver: ea09, port: /dev/null}"],
     "hardware.camera: missing: name the camera"),
    (SERIAL, ["--port", "/dev/null", "--set", "hardware.camera={driver: rest}"],
     "hardware.camera.url: missing: a rest camera uses hardware.base.url only when"),
])
def test_check_bad_input_exits_2(mission: str, extra: list[str], message: str,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["hw", "check", mission, *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err


def test_run_refuses_the_placeholders_before_anything_opens(
        capsys: pytest.CaptureFixture[str]) -> None:
    for mission in (SERIAL, API1, REST):
        assert cli.main(["run", mission, "--no-display"]) == 2
        err = capsys.readouterr().err
        assert "is a placeholder" in err and len(err.strip().splitlines()) == 1


def _emulate(base: str, env: dict[str, str], cwd: Path) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "gridbt", "hw", "emulate", API1, "--base", base,
         "--password-env", ENV, "--duration", "60", "--latency-ms", "50"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=cwd)
    lines: list[str] = []
    assert proc.stdout is not None
    while not any(line.startswith("stopping after") for line in lines):
        line = proc.stdout.readline()
        assert line, f"emulate ended early: {proc.stderr.read() if proc.stderr else ''}"
        lines.append(line)
    return proc, "".join(lines)


@pytest.mark.hil  # two processes talking over wall-time links (timeouts under load)
@pytest.mark.parametrize("base", ["ea09", pytest.param("api1", marks=pytest.mark.slow)])
def test_emulate_then_check_against_it(base: str, tmp_path: Path) -> None:
    password = "emu-" + secrets.token_hex(8)
    env = {**os.environ, ENV: password, "PYTHONPATH": str(ROOT)}
    proc, text = _emulate(base, env, tmp_path)
    try:
        assert re.search(r"camera      vapix http://127\.0\.0\.1:\d+  \(Digest auth", text)
        check = re.search(r"gridbt hw check (.*)", text).group(1)
        assert password not in text
        import shlex

        out = subprocess.run(
            [sys.executable, "-m", "gridbt", "hw", "check", *shlex.split(check), "--frames",
             "3", "--save", str(tmp_path / "f.png")],
            capture_output=True, text=True, env=env, timeout=60)
        assert out.returncode == 0, out.stdout + out.stderr
        assert f"base       {base} " in out.stdout and "firmware 670" in out.stdout
        assert "latency median" in out.stdout and password not in out.stdout + out.stderr
    finally:
        proc.send_signal(signal.SIGINT)
        rest, err = proc.communicate(timeout=15)
    assert proc.returncode == 0, err
    assert re.search(r"served \d+ drive requests and \d+ camera frames", rest)


def test_check_while_another_client_drives_names_passive_mode(
        camera: tuple[VapixEmulator, str], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    from gridbt.hw.drivers.api1 import Api1Base

    cam, _ = camera
    with Api1Emulator() as robot, Api1Base("127.0.0.1", robot.port):
        rc = cli.main(["hw", "check", API1, "--host", "127.0.0.1", "--port", str(robot.port),
                       "--camera-url", cam.url, "--password-env", ENV, "--frames", "1",
                       "--save", str(tmp_path / "f.png")])
    out = capsys.readouterr()
    assert rc == 1
    assert (f"FAILED: robot at 127.0.0.1:{robot.port} serves this client in passive mode: "
            "another client is in control") in out.out
    assert robot.passive_clients == 1


def test_check_saves_a_frame_only_when_asked(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str],
                                            no_leaked_threads: None) -> None:
    """#28.3: nothing is written into the current folder unless --save names a file."""
    monkeypatch.chdir(tmp_path)
    with RestEmulator() as robot:
        assert cli.main(["hw", "check", REST, "--url", robot.url, "--frames", "1"]) == 0
        assert list(tmp_path.iterdir()) == []
        assert "saved" not in capsys.readouterr().out
        assert cli.main(["hw", "check", REST, "--url", robot.url, "--frames", "1",
                         "--save", "one.png"]) == 0
    assert [p.name for p in tmp_path.iterdir()] == ["one.png"]
    assert "saved      one.png" in capsys.readouterr().out


@pytest.mark.parametrize("mission,extra,key", [
    (SERIAL, [], "hardware.base.port"),
    (REST, [], "hardware.base.url"),
    (SERIAL, ["--port", "/dev/null", "--camera-url", "http://127.0.0.1:9",
              "--set", "hardware.camera.resolution=320x240"], "hardware.camera.resolution"),
])
def test_check_errors_name_the_file(mission: str, extra: list[str], key: str,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    """#28.4: `FILE: key: …` like every other command."""
    assert cli.main(["hw", "check", mission, *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"gridbt: error: {mission}: {key}: "), err
    assert cli.main(["hw", "check", mission, "--wheels", "--yes", *extra]) == 2
    assert capsys.readouterr().err.strip().startswith(f"gridbt: error: {mission}: {key}: ")


@pytest.mark.parametrize("setting,rc,verdict", [
    ("normal", 0, "agrees"), ("slow", 1, "speed setting looks like slow (0.5)")])
def test_wheels_on_rest_drives_body_motions_and_names_the_speed_setting(
        setting: str, rc: int, verdict: str, capsys: pytest.CaptureFixture[str],
        no_leaked_threads: None) -> None:
    """#23.3: on REST, forward / sideways / rotate against the robot's own odometry; a
    robot whose speed setting is not normal (controld3 scales every command) fails."""
    with RestEmulator(speed_setting=setting) as robot:
        assert cli.main(["hw", "check", REST, "--url", robot.url, "--wheels", "--yes",
                         "--json"]) == rc
    data = json.loads(capsys.readouterr().out)
    assert [m["motion"] for m in data["motions"]] == ["forward", "sideways", "rotate"]
    assert {m["verdict"] for m in data["motions"]} == {verdict}, data


def test_wheels_on_rest_finds_a_sign_error(capsys: pytest.CaptureFixture[str],
                                           no_leaked_threads: None) -> None:
    """A robot whose y axis runs the other way (what a wrong sign looks like)."""
    from gridbt.hw.emulators import StandaloneRobot

    class Mirrored(StandaloneRobot):
        def command(self, vx: float, vy: float, omega: float) -> None:
            super().command(vx, -vy, omega)

    with RestEmulator(Mirrored(), speed_setting="normal") as robot:
        assert cli.main(["hw", "check", REST, "--url", robot.url, "--wheels", "--yes"]) == 1
    out = capsys.readouterr()
    assert "sideways  command +100 mm/s  odometry -100 mm/s" in out.out, out.out
    assert "gridbt: error: hw check --wheels: sideways: wrong sign" in out.err
