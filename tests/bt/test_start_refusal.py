"""#23.6: the battery's chemistry sets its limit, and a mission whose battery is already
below it, or whose bumper is already pressed, is refused before anything moves (exit 1,
the reason, distance 0, only zero set-points)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gridbt.bt.guard_config import GuardsConfig, battery_limit_v
from gridbt.cli import main as cli
from tests.conftest import LAB


def run(tmp_path: Path, capsys: pytest.CaptureFixture[str], *sets: str
        ) -> tuple[int, dict[str, object], list[dict[str, object]]]:
    trace = tmp_path / "trace.jsonl"
    args = ["run", str(LAB), "--no-display", "--json", "--trace", str(trace)]
    for s in sets:
        args += ["--set", s]
    rc = cli.main(args)
    summary = json.loads(capsys.readouterr().out)
    return rc, summary, [json.loads(x) for x in trace.read_text().splitlines()]


def refused(rc: int, summary: dict[str, object], records: list[dict[str, object]],
            reason: str) -> None:
    assert rc == 1
    assert summary["status"] == "FAILURE" and summary["reason"] == reason
    assert summary["distance_mm"] == 0.0 and summary["final_node"] == "A"
    assert all(r["setpoint"] == [0.0, 0.0, 0.0] for r in records)


def test_a_low_battery_at_the_start_is_refused(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    rc, summary, records = run(tmp_path, capsys, "sim.battery.full_v=20")
    refused(rc, summary, records, "battery low")
    assert summary["ticks"] == 1


def test_a_nimh_pack_at_21_5_v_is_not_low(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    rc, summary, _ = run(tmp_path, capsys, "guards.battery_type=nimh", "sim.battery.full_v=21.5")
    assert rc == 0 and summary["status"] == "SUCCESS"
    # the same pack read as lead (the default) is below its 22.5 V sleep: refused
    rc, summary, records = run(tmp_path, capsys, "sim.battery.full_v=21.5")
    refused(rc, summary, records, "battery low")


def test_a_drop_at_zero_applies_from_the_first_reading(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, summary, records = run(tmp_path, capsys, "sim.battery.drop_at_s=0",
                               "sim.battery.drop_to_v=20")
    refused(rc, summary, records, "battery low")


@pytest.mark.parametrize("on_collision", ["stop", "replan"])
def test_a_bumper_pressed_at_the_start_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], on_collision: str) -> None:
    """A post touching the robot at A (radius 185 mm; the post 190 mm ahead, radius 20)."""
    rc, summary, records = run(
        tmp_path, capsys, f"guards.on_collision={on_collision}",
        "obstacles=[{shape: cylinder, center_mm: [0, 190], radius_mm: 20}]")
    refused(rc, summary, records, "bumper pressed at the start")


def test_the_limit_by_chemistry() -> None:
    assert battery_limit_v(GuardsConfig()) == 22.5
    assert battery_limit_v(GuardsConfig(battery_type="nimh")) == 21.0
    assert battery_limit_v(GuardsConfig(battery_type="auto")) == 22.5
    assert battery_limit_v(GuardsConfig(battery_type="auto"), "NiMH") == 21.0
    assert battery_limit_v(GuardsConfig(battery_type="auto"), "lead acid") == 22.5
    assert battery_limit_v(GuardsConfig(battery_type="nimh", battery_min_v=18.0)) == 18.0
