"""Robotino 4 REST: the emulator over plain HTTP, RestBase and RestCamera against it."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import pytest
import requests

from gridbt.errors import BaseError, CameraError
from gridbt.hw.drivers.rest import RestBase, RestCamera
from gridbt.hw.emulators import RestEmulator, StandaloneRobot, VapixEmulator
from gridbt.hw.interfaces import Pose
from tests.conftest import wait_for

pytestmark = pytest.mark.usefixtures("no_leaked_threads")


@pytest.fixture
def emu() -> Iterator[RestEmulator]:
    with RestEmulator() as e:
        yield e


# ----- the emulator over plain HTTP -----
def test_emulator_endpoints(emu: RestEmulator) -> None:
    with requests.Session() as s:
        assert s.get(emu.url + "/data/bumper?sid=t", timeout=2).json() == {"value": False}
        d = s.get(emu.url + "/data/distancesensorarray", timeout=2).json()
        assert len(d) == 9 and all(isinstance(v, float) for v in d)
        p = s.get(emu.url + "/data/powermanagement", timeout=2).json()
        assert p["voltage"] == pytest.approx(24.0) and p["batteryLow"] is False
        assert s.post(emu.url + "/data/omnidrive", json=[0.1, 0.0, 0.0], timeout=2).ok
        time.sleep(0.1)
        o = s.get(emu.url + "/data/odometry", timeout=2).json()
        assert len(o) == 7 and o[0] > 0.005 and o[3] == pytest.approx(0.1)
        r = s.get(emu.url + "/cam0", timeout=2)
        assert r.headers["Content-Type"] == "image/jpeg" and r.content[:2] == b"\xff\xd8"
        assert s.put(emu.url + "/data/omnidrive", data=b"[1, 2]", timeout=2).status_code == 400
        assert s.get(emu.url + "/data/nothing", timeout=2).status_code == 404
    # nothing re-sent: the robot stops after 200 ms
    assert wait_for(lambda: emu.watchdog_stops == 1, 1.0)
    assert emu.robot.sensors()["odometry"][3] == 0.0


# ----- RestBase -----
@pytest.mark.hil  # asserts on wall time
def test_base_reads_polls_and_drives(emu: RestEmulator) -> None:
    emu.robot.distances_m = [0.1, 0.2, 0.3, 0.4, 0.41, 0.05, 0.15, 0.25, 0.35]
    emu.robot.battery_v = 23.1
    with RestBase(emu.url, cycle_ms=40, start_pose=Pose(1000.0, 0.0, 90.0)) as base:
        f = base.read()
        assert f.battery_v == pytest.approx(23.1) and f.bumper is False
        assert f.distances_m == pytest.approx(emu.robot.distances_m, abs=0.005)
        assert len(f.extra["distances_raw"]) == 9 and f.extra["ir_units"] == "volts"
        t_end = time.monotonic() + 0.5
        while time.monotonic() < t_end:
            base.set_velocity(200.0, 0.0, 0.0)  # forward = north
            time.sleep(0.02)
        f = base.read()
        drives = [t for t, _ in emu.drives]
        assert max(b - a for a, b in zip(drives, drives[1:])) < 0.1  # every cycle
        assert emu.drives[-1][1] == pytest.approx((0.2, 0.0, 0.0))   # m/s
        assert f.odometry.y > 60 and f.odometry.x == pytest.approx(1000.0, abs=2.0)
        assert f.velocity.vx == pytest.approx(200.0, abs=1.0)
        powers = [p for m, p, _ in emu.log if p == "/data/powermanagement"]
        bumpers = [p for m, p, _ in emu.log if p == "/data/bumper"]
        assert 1 <= len(powers) <= 3 < 8 <= len(bumpers)   # power at 1-2 Hz only
        emu.robot.bumper = True
        assert wait_for(lambda: base.read().bumper)
    assert emu.drives[-1][1] == (0.0, 0.0, 0.0)  # close posted zero last


@pytest.mark.hil  # asserts on wall time
def test_read_never_blocks_on_a_slow_robot(emu: RestEmulator) -> None:
    with RestBase(emu.url, timeout_ms=500, silent_ms=2000) as base:
        emu.latency_s = 0.15
        time.sleep(0.2)
        t0 = time.monotonic()
        for _ in range(20):
            base.read()
        assert time.monotonic() - t0 < 0.05
        emu.latency_s = 0.0


def test_metres(emu: RestEmulator) -> None:
    emu.ir_units = "metres"
    emu.robot.distances_m = [0.2] * 9
    with RestBase(emu.url, ir_units="metres") as base:
        assert base.read().distances_m == pytest.approx([0.2] * 9)


def test_transient_errors_are_ridden_out(emu: RestEmulator) -> None:
    with RestBase(emu.url, silent_ms=500) as base:
        emu.fail_next(500, 3)
        emu.garbage_next(2)
        emu.drop_next(1)
        time.sleep(0.4)
        base.read()
        assert base.bad_frames >= 3


@pytest.mark.hil  # asserts on wall time
@pytest.mark.parametrize("fault,message", [
    ("silent", "no answer within"),
    pytest.param("500", "answered HTTP 500", marks=pytest.mark.slow),
    ("garbage", "not JSON"),
    pytest.param("close", "connection refused", marks=pytest.mark.slow),
])
def test_a_robot_that_stays_broken_latches_a_named_error(emu: RestEmulator, fault: str,
                                                         message: str) -> None:
    base = RestBase(emu.url, cycle_ms=50, timeout_ms=100, silent_ms=400)
    try:
        base.set_velocity(100.0, 0.0, 0.0)
        t0 = time.monotonic()
        if fault == "silent":
            emu.silent = True
        elif fault == "500":
            emu.fail_next(500, 1000)
        elif fault == "garbage":
            emu.garbage_next(1000)
        else:
            emu.close()
        with pytest.raises(BaseError) as info:
            while time.monotonic() - t0 < 3.0:
                base.read()
                base.set_velocity(100.0, 0.0, 0.0)
                time.sleep(0.01)
        assert time.monotonic() - t0 < 0.4 + 0.1 + 0.15  # silent_ms + a cycle + a timeout
        assert f"robot at {emu.url} not answering: no complete poll for 400 ms" in str(info.value)
        assert message in str(info.value)
    finally:
        emu.silent = False
        base.close()


@pytest.mark.hil  # asserts on wall time
def test_not_a_rest_robot_fails_at_once() -> None:
    with VapixEmulator(auth="none") as cam:
        t0 = time.monotonic()
        with pytest.raises(BaseError, match=r"POST /data/omnidrive answered HTTP 501|HTTP 404"):
            RestBase(cam.url)
        assert time.monotonic() - t0 < 1.0


def test_odometry_is_placed_at_the_start_pose() -> None:
    robot = StandaloneRobot()
    with RestEmulator(robot) as emu:
        robot.command(0.0, 0.0, 0.0)
        robot._pose[:] = (5.0, -3.0, math.radians(30))  # wherever the robot was switched on
        with RestBase(emu.url, start_pose=Pose(0.0, 0.0, 180.0)) as base:
            for _ in range(20):
                base.set_velocity(100.0, 0.0, 0.0)
                time.sleep(0.02)
            o = base.read().odometry
    assert o.x < -20 and abs(o.y) < 2.0 and o.phi_deg == pytest.approx(180.0, abs=0.5)


# ----- RestCamera -----
@pytest.mark.hil  # asserts on wall time
def test_camera_frames_and_size(emu: RestEmulator) -> None:
    with RestCamera(emu.url, size=(160, 120)) as cam:
        t0 = time.monotonic()
        f = cam.grab()
        assert f.image.shape == (120, 160, 3) and t0 - 0.5 < f.stamp <= time.monotonic()
        emu.garbage_next(1)  # a truncated JPEG is retried
        assert cam.grab().image.shape == (120, 160, 3)
        emu.fail_next(503, 5)
        with pytest.raises(CameraError, match=r"/cam0 failed after 3 attempts: HTTP 503"):
            cam.grab()
    with pytest.raises(CameraError, match=r"sends 160x120 frames but lab.yaml is for 320x240"):
        RestCamera(emu.url, size=(320, 240), calibration_name="lab.yaml")


def test_camera_not_found_is_not_retried(emu: RestEmulator) -> None:
    with pytest.raises(CameraError, match="answered /cam0 with HTTP 404"):
        RestCamera(emu.url + "/nothing", size=(160, 120))
    assert [p for _, p, _ in emu.log] == ["/nothing/cam0"]


# ----- readings no robot can produce (#29.1) -----
@pytest.mark.parametrize("pose,message", [
    ((1e308, 0.0, 0.0), "impossible odometry"),        # finite, and overflows once scaled
    ((3.0, 0.0, 0.0), "odometry jumped"),              # 3 m between two 50 ms readings
])
def test_odometry_no_robot_can_report_is_an_error_naming_the_link(
        pose: tuple[float, float, float], message: str) -> None:
    robot = StandaloneRobot()
    with RestEmulator(robot) as emu:
        base = RestBase(emu.url, cycle_ms=50)
        try:
            base.set_velocity(100.0, 0.0, 0.0)
            time.sleep(0.1)
            with robot._lock:
                robot._pose[:] = pose
            with pytest.raises(BaseError, match=f"robot at {emu.url}: {message}"):
                t0 = time.monotonic()
                while time.monotonic() - t0 < 2.0:
                    f = base.read()
                    assert math.isfinite(f.odometry.x)   # never handed out
                    base.set_velocity(100.0, 0.0, 0.0)
                    time.sleep(0.01)
        finally:
            base.close()
        assert emu.drives[-1][1] == (0.0, 0.0, 0.0)   # zero on the wire last


def test_a_heading_wrapping_at_pi_is_unwrapped() -> None:
    """The robot wraps its odometry heading to [-π, π): a turn through π is one turn."""
    robot = StandaloneRobot()
    with RestEmulator(robot) as emu:
        with robot._lock:
            robot._pose[:] = (0.0, 0.0, math.pi - 0.05)
        real = robot.sensors

        def wrapped() -> dict:
            s = real()
            s["odometry"][2] = (s["odometry"][2] + math.pi) % (2 * math.pi) - math.pi
            return s

        robot.sensors = wrapped  # type: ignore[method-assign]
        with RestBase(emu.url, start_pose=Pose(0.0, 0.0, 0.0)) as base:
            t_end = time.monotonic() + 1.0
            seen = []
            while time.monotonic() < t_end:
                base.set_velocity(0.0, 0.0, 30.0)    # 30 deg/s through +π
                seen.append(base.read().odometry.phi_deg)
                time.sleep(0.02)
    steps = [b - a for a, b in zip(seen, seen[1:])]
    assert max(abs(s) for s in steps) < 5.0
    assert seen[-1] > 4.0   # turned on past π (2.9° away at the start), no 360° jump back


# ----- Robotino 4: power, chargers, digital outputs -----
def test_emulator_charger_and_digital_output_endpoints(emu: RestEmulator) -> None:
    """The fields third-party clients read: powermanagement `ext_power`, `num_chargers`;
    /data/charger0 `state`, `state_number`, `batteryVoltage`, `chargingCurrent`, …; POST
    /data/digitaloutput {"num", "val"}; GET /data/digitaloutputstatus (8 bools)."""
    with requests.Session() as s:
        p = s.get(emu.url + "/data/powermanagement", timeout=2).json()
        assert p["ext_power"] is False and p["num_chargers"] == 2
        c = s.get(emu.url + "/data/charger1", timeout=2).json()
        assert c["chargerNumber"] == 1 and {"bat1temp", "bat2temp", "batteryVoltage",
                                            "chargingCurrent", "state", "state_number",
                                            "time", "version"} <= set(c)
        assert s.get(emu.url + "/data/charger2", timeout=2).status_code == 404
        assert s.post(emu.url + "/data/digitaloutput", json={"num": 5, "val": True},
                      timeout=2).ok
        assert s.get(emu.url + "/data/digitaloutputstatus", timeout=2).json()[5] is True
        assert s.post(emu.url + "/data/digitaloutput", json={"num": 9, "val": True},
                      timeout=2).status_code == 400
    assert emu.output_posts == [(5, True)]


def test_base_reports_external_power_and_the_charger(emu: RestEmulator) -> None:
    with RestBase(emu.url, cycle_ms=40, power_period_ms=500) as base:
        f = base.read()
        assert f.extra["ext_power"] is False and f.extra["num_chargers"] == 2
        assert f.extra["charger0"]["state"] == "idle"
        assert f.extra["charger0"]["battery_v"] == pytest.approx(24.0)
        emu.ext_power = True   # docked: on the charging station
        assert wait_for(lambda: base.read().extra["ext_power"] is True, 2.0)
        assert wait_for(lambda: base.read().extra["charger0"]["state"] == "charging", 2.0)
        assert base.read().extra["charger0"]["current_a"] == pytest.approx(1.5)


def test_a_robot_without_chargers_shows_none(emu: RestEmulator) -> None:
    emu.num_chargers = 0
    with RestBase(emu.url, cycle_ms=40) as base:
        assert base.read().extra["charger0"] is None
    assert not any(path.startswith("/data/charger") for _, path, _ in emu.log)


def test_the_signal_action_switches_a_rest_output(emu: RestEmulator) -> None:
    """The `signal` node action on a REST base: /data/digitaloutput on, then off once the
    pulse is over; the emulator records both posts."""
    from gridbt.bt.node_actions import Signal
    from gridbt.testing import robot_context, tick, tick_until

    with RestBase(emu.url, cycle_ms=40) as base:
        ctx = robot_context()
        ctx.base = base
        signal = Signal(name="Signal output 3", output=3, pulse_s=0.3)
        signal.setup(context=ctx)
        tick(signal, ctx)
        assert wait_for(lambda: emu.output_posts == [(3, True)], 2.0)
        assert emu.outputs[3] is True
        ctx.clock.advance(0.35)
        tick_until(signal, lambda b: b.status.name == "SUCCESS", max_ticks=5)
        assert wait_for(lambda: emu.output_posts == [(3, True), (3, False)], 2.0)
        assert wait_for(lambda: base.read().extra["digital_outputs"] == 0, 1.0)
        with pytest.raises(ValueError):
            base.set_output(8, True)


def test_emulator_ignores_motion_just_after_a_bump(emu: RestEmulator) -> None:
    """REC's daemon: after the bumper closes, motion is ignored for a while (1 s; 0.3 s
    here to keep the test short); then commands are obeyed again."""
    emu.bump_hold_s = 0.3
    with requests.Session() as s:
        assert s.post(emu.url + "/data/omnidrive", json=[0.2, 0.0, 0.0], timeout=2).ok
        assert emu.robot.sensors()["odometry"][3] == pytest.approx(0.2)
        emu.robot.bumper = True                               # the bump
        assert wait_for(lambda: emu.bump_holds == 1, 1.0)
        assert emu.robot.sensors()["odometry"][3] == 0.0      # stopped at once
        assert s.post(emu.url + "/data/omnidrive", json=[-0.1, 0.0, 0.0], timeout=2).ok
        assert emu.holding() and emu.robot.sensors()["odometry"][3] == 0.0
        assert wait_for(lambda: not emu.holding(), 1.0)
        assert s.post(emu.url + "/data/omnidrive", json=[-0.1, 0.0, 0.0], timeout=2).ok
        assert emu.robot.sensors()["odometry"][3] == pytest.approx(-0.1)  # backing off
        assert emu.bump_holds == 1          # still pressed: one bump, one hold
