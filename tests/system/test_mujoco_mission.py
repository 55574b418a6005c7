"""The lab mission on `sim.renderer: mujoco` (slow: ten seeds on each renderer)."""

from __future__ import annotations

import pytest

from gridbt.app.runner import RunOptions, run_mission
from gridbt.errors import ConfigError
from gridbt.mission.loading import load_mission
from tests.conftest import LAB

pytestmark = pytest.mark.slow


def _run(renderer: str, seed: int) -> tuple[str, float, float]:
    mission = load_mission(LAB, [f"sim.renderer={renderer}", f"sim.seed={seed}"])
    summary, ex = run_mission(mission, RunOptions())
    return summary.status, summary.time_s, float(ex.ground_truth.final_truth["final_error_mm"])


def test_lab_mission_on_mujoco_frames_ten_seeds():
    from gridbt.hw.sim.mjrender import load_mujoco

    try:
        load_mujoco()
    except ConfigError:
        pytest.skip("the mujoco package is not installed (gridbt[mujoco])")
    rows = []
    for seed in range(1, 11):
        status, t_mj, err = _run("mujoco", seed)
        _, t_gb, _ = _run("gridbt", seed)
        rows.append((seed, status, err, t_mj, t_gb))
    report = "; ".join(f"seed {s}: {st} {e:.1f} mm {a:.2f}/{b:.2f} s" for s, st, e, a, b in rows)
    assert all(st == "SUCCESS" for _, st, _, _, _ in rows), report
    assert all(e <= 20.0 for _, _, e, _, _ in rows), report
    assert all(abs(a / b - 1.0) <= 0.05 for _, _, _, a, b in rows), report
    print(report)
