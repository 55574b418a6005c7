"""The lab mission and the bad day on `sim.renderer: mujoco`, each seed beside the same
seed on gridbt's renderer, and the lab mission on `sim.physics: mujoco`; judged by ground
truth (slow: a few seeds here; `bench/tracking.py --renderer mujoco` runs ten of each:
measured lab 10/10 SUCCESS, worst 13.1 mm, mean time 10.98 s against 10.99 s; bad day
10/10, worst 23.8 mm, 12.22 s against 12.38 s)."""

from __future__ import annotations

import pytest

from gridbt.app.runner import RunOptions, run_mission
from gridbt.errors import ConfigError
from gridbt.mission.loading import load_mission
from tests.conftest import LAB, MISSIONS

pytestmark = pytest.mark.slow

BAD_DAY = MISSIONS / "lab_bad_day.yaml"


@pytest.fixture(autouse=True)
def _need_mujoco() -> None:
    from gridbt.hw.sim.mjrender import load_mujoco

    try:
        load_mujoco()
    except ConfigError:
        pytest.skip("the mujoco package is not installed (gridbt[mujoco])")


def _run(path, seed: int, *sets: str) -> tuple[str, float, float]:
    mission = load_mission(path, [f"sim.seed={seed}", *sets])
    summary, ex = run_mission(mission, RunOptions())
    return summary.status, summary.time_s, float(ex.final_truth["final_error_mm"])


def _beside(path, seeds: range, within_mm: float) -> None:
    rows = []
    for seed in seeds:
        status, t_mj, err = _run(path, seed, "sim.renderer=mujoco")
        _, t_gb, _ = _run(path, seed, "sim.renderer=gridbt")
        rows.append((seed, status, err, t_mj, t_gb))
    report = "; ".join(f"seed {s}: {st} {e:.1f} mm {a:.2f}/{b:.2f} s" for s, st, e, a, b in rows)
    assert all(st == "SUCCESS" for _, st, _, _, _ in rows), report
    assert all(e <= within_mm for _, _, e, _, _ in rows), report
    assert all(abs(a / b - 1.0) <= 0.05 for _, _, _, a, b in rows), report
    print(report)


def test_lab_mission_on_mujoco_frames():
    """SUCCESS within 20 mm, the time within 5 % of the gridbt renderer's, seed by seed."""
    _beside(LAB, range(1, 4), 20.0)


def test_bad_day_on_mujoco_frames():
    """The bad day (everything turned up): SUCCESS never more than 50 mm off, the time
    within 5 % of the gridbt renderer's."""
    _beside(BAD_DAY, range(1, 3), 50.0)


def test_lab_mission_on_mujoco_physics():
    """The body moved by MuJoCo (three wheel actuators), frames by MuJoCo too: SUCCESS
    within 20 mm of I by ground truth."""
    for seed in (1, 2):
        status, _, err = _run(LAB, seed, "sim.physics=mujoco", "sim.renderer=mujoco")
        assert status == "SUCCESS" and err <= 20.0, (seed, status, err)
