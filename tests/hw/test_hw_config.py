"""The `hardware:` section: one section per driver, no default address anywhere, the
examples' placeholders refused, and the tests themselves held to the loopback."""

from __future__ import annotations

import dataclasses
import re
import socket
from pathlib import Path

import pytest

from gridbt.config import schema
from gridbt.errors import ConfigError
from gridbt.hw.factory import check_config, open_hardware
from gridbt.hw.hardware import (
    Api1Config,
    Ea09Config,
    HardwareConfig,
    RestCameraConfig,
    RestConfig,
    VapixConfig,
)
from gridbt.hw.interfaces import Pose
from gridbt.mission.loading import load_mission

ROOT = Path(__file__).resolve().parents[2]


def test_each_driver_loads_its_own_section() -> None:
    hw = schema.load(HardwareConfig, {
        "base": {"driver": "api1", "host": "127.0.0.1", "port": 80},
        "camera": {"driver": "vapix", "url": "http://127.0.0.1:8080"}}, "hardware")
    assert isinstance(hw.base, Api1Config) and hw.base.cycle_ms == 30.0
    assert isinstance(hw.camera, VapixConfig) and hw.camera.user == "root"
    hw = schema.load(HardwareConfig, {"base": {"driver": "rest", "url": "http://127.0.0.1"},
                                      "camera": {"driver": "rest"}}, "hardware")
    assert isinstance(hw.base, RestConfig) and isinstance(hw.camera, RestCameraConfig)
    assert hw.base.ir_units == "volts" and hw.camera.url is None
    hw = schema.load(HardwareConfig, {"base": {"driver": "ea09", "port": "/dev/ttyUSB0"}},
                     "hardware")
    assert isinstance(hw.base, Ea09Config) and hw.camera is None
    assert schema.load(HardwareConfig, None, "hardware") == HardwareConfig()


@pytest.mark.parametrize("data,message", [
    ({"base": {"driver": "api1", "host": "h", "port": 80, "url": "x"}},
     "hardware.base.url: unknown key"),
    ({"base": {"driver": "rest", "url": "ftp://h"}}, "hardware.base.url: is not an http://"),
    ({"base": {"driver": "rest", "url": "http://u:pw@h"}}, "no credentials in the URL"),
    ({"base": {"driver": "rest", "url": "http://h", "cycle_ms": 150}},
     "hardware.base.cycle_ms: must be at most 100"),
    ({"base": {"driver": "api1", "host": "h", "port": 0}}, "hardware.base.port: must be at least"),
    ({"base": {"driver": "rest", "url": "http://h", "ir_units": "inches"}},
     "hardware.base.ir_units: 'inches' is not one of volts, metres"),
    ({"base": "api1"}, "hardware.base: expected a mapping with a driver"),
    ({"camera": {"driver": "axis"}}, "hardware.camera.driver: 'axis' is not one of vapix, rest"),
])
def test_bad_sections_name_the_key(data: dict, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        schema.load(HardwareConfig, data, "hardware")
    assert message in str(info.value)
    assert "pw" not in str(info.value)


def test_no_address_or_port_has_a_default() -> None:
    for cls, keys in ((Ea09Config, ("port",)), (Api1Config, ("host", "port")),
                      (RestConfig, ("url",)), (VapixConfig, ("url",))):
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for key in keys:
            f = fields[key]
            assert f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    assert HardwareConfig().base is None and HardwareConfig().camera is None


def test_examples_carry_placeholders_and_no_address() -> None:
    hardware = sorted((ROOT / "missions").glob("*.yaml"))
    names = set()
    for path in hardware:
        m = load_mission(path)
        if m.robot != "robotino":
            continue
        names.add(m.hardware.base.driver)
        with pytest.raises(ConfigError, match="is a placeholder"):
            check_config(m.hardware, (160, 120))
    assert names == {"ea09", "api1", "rest"}  # one hardware mission per driver
    ipv4 = re.compile(r"\b\d{1,3}\.\d{1,3}\.\d{1,3}\.\d{1,3}\b")
    files = [*ROOT.glob("gridbt/**/*.py"), *ROOT.glob("missions/**/*.yaml"), ROOT / "README.md"]
    for path in files:
        for addr in ipv4.findall(path.read_text(encoding="utf-8")):
            assert addr == "127.0.0.1", f"{path.relative_to(ROOT)} names {addr}"


def test_open_hardware_refuses_before_opening_anything() -> None:
    hw = HardwareConfig(base=Api1Config(driver="api1", host="ROBOT", port=80),
                        camera=VapixConfig(driver="vapix", url="http://127.0.0.1:9"))
    with pytest.raises(ConfigError, match="hardware.base.host: 'ROBOT' is a placeholder"):
        open_hardware(hw, start_pose=Pose(), camera_resolution=(160, 120))
    with pytest.raises(ConfigError, match="hardware.base: missing"):
        open_hardware(HardwareConfig(), start_pose=Pose(), camera_resolution=(160, 120))


def test_the_tests_cannot_reach_beyond_the_loopback() -> None:
    s = socket.socket()
    try:
        with pytest.raises(AssertionError, match="tests talk to 127.0.0.1 only"):
            s.connect(("192.0.2.1", 80))  # refused before any packet leaves
    finally:
        s.close()


# ----- base.geometry (REC's controld2.conf and controld3.conf drive layouts) -----
def test_geometry_defaults_per_driver_and_custom_numbers() -> None:
    from gridbt.hw.factory import omni_geometry
    from gridbt.hw.hardware import GeometryConfig, describe_geometry

    ea09 = schema.load(Ea09Config, {"driver": "ea09", "port": "/dev/ttyUSB0"}, "base")
    api1 = schema.load(Api1Config, {"driver": "api1", "host": "127.0.0.1", "port": 80}, "base")
    rest = schema.load(RestConfig, {"driver": "rest", "url": "http://127.0.0.1"}, "base")
    assert ea09.geometry == "robotino2" and api1.geometry == "robotino2"
    assert rest.geometry == "robotino3"
    g2, g3 = omni_geometry("robotino2"), omni_geometry("robotino3")
    # controld2.conf: rb=0.132 rw=0.040 gear=16; controld3.conf: rb=0.175 rw=0.060 gear=32
    assert (g2.wheel_radius_mm, g2.base_radius_mm, g2.gear) == (40.0, 132.0, 16.0)
    assert (g3.wheel_radius_mm, g3.base_radius_mm, g3.gear) == (60.0, 175.0, 32.0)
    assert describe_geometry("robotino3") == ("robotino3 (wheel radius 60 mm, centre to wheel "
                                              "175 mm, gear 32)")
    custom = schema.load(Ea09Config, {"driver": "ea09", "port": "/dev/ttyUSB0", "geometry": {
        "wheel_radius_mm": 40, "centre_to_wheel_mm": 125, "gear": 16}}, "base")
    assert isinstance(custom.geometry, GeometryConfig)
    assert omni_geometry(custom.geometry).base_radius_mm == 125.0
    assert describe_geometry(custom.geometry).startswith("custom (wheel radius 40 mm")


@pytest.mark.parametrize("value,words", [
    ("robotino9", "robotino2, robotino3"),
    ({"wheel_radius_mm": 0, "centre_to_wheel_mm": 132, "gear": 16}, "greater than 0"),
    ({"wheel_radius_mm": 40, "gear": 16}, "centre_to_wheel_mm"),
])
def test_bad_geometry_is_named(value: object, words: str) -> None:
    with pytest.raises(ConfigError, match="geometry") as exc:
        schema.load(RestConfig, {"driver": "rest", "url": "http://127.0.0.1",
                                 "geometry": value}, "base")
    assert words in str(exc.value)
