"""Closed loop on the simulator: the mission tree's skills (camera frames → detect_line →
controllers → base) ticked by the executive, every leg scored against ground truth."""

from __future__ import annotations

import pytest

from gridbt.app.runner import RunOptions, run_mission
from gridbt.executive.loop import OperatorScript
from gridbt.executive.scoring import LegScorer, ScoredMotion
from gridbt.mission.loading import load_mission
from tests.conftest import LAB


def drive(*overrides: str, speed: float = 300.0, compensate: bool = True,
          script: list[tuple[float, str]] | None = None, unsure_ok: bool = False
          ) -> tuple[list[ScoredMotion], LegScorer, object]:
    """Run the lab mission with `overrides` through the executive; the scored legs."""
    mission = load_mission(LAB, [f"control.speed_mm_s={speed}",
                                 f"control.latency_compensation={str(compensate).lower()}",
                                 *overrides])
    scorer = LegScorer()
    observers = [scorer] + ([OperatorScript(script)] if script else [])
    summary, ex = run_mission(mission, RunOptions(observers=observers))
    assert summary.status == "SUCCESS" or (unsure_ok and summary.reason == "arrival unsure"), \
        summary
    return scorer.legs, scorer, ex


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_edge_at_300_with_default_latency(seed):
    legs, _, ex = drive("goal.node=D", f"sim.seed={seed}")
    assert ex.mission.sim.camera.latency_ms == 230.0
    [leg] = legs
    assert leg.kind == "edge" and leg.ok, leg.reason
    assert leg.rms_mm <= 10.0
    assert leg.max_mm <= 25.0
    assert abs(leg.stop_error_mm) <= 20.0
    assert leg.relocalised > 0                        # the crossing at D corrected odometry
    assert leg.frames == leg.observations > 10        # every new frame went through detect_line


def test_edge_recovers_from_a_bad_start():
    [leg], _, _ = drive("goal.node=D", "sim.start_error=[0, 25, 3]")
    assert leg.ok and abs(leg.stop_error_mm) <= 20.0
    assert abs(leg.end_lateral_mm) < 8.0
    assert max(abs(c) for c in leg.cross_track_mm[-20:]) < 8.0
    assert max(abs(c) for c in leg.cross_track_mm[:3]) > 15.0   # it did start off the tape


def test_without_compensation_is_measurably_worse():
    [on], _, _ = drive("goal.node=D", compensate=True)
    [off], _, _ = drive("goal.node=D", compensate=False, unsure_ok=True)
    assert on.ok and off.ok
    # the crossing seen 230 ms ago is taken as now: the robot overshoots the node (and
    # its sightings disagree: the arrival ends `arrival unsure`, not SUCCESS)
    assert abs(off.stop_error_mm) > abs(on.stop_error_mm) + 30.0


@pytest.mark.parametrize("start, goal, heading, turn", [
    ("A", "D", "E", "R"),   # right at D, onto the tape D→E
    ("B", "E", "W", "L"),   # left at E, onto E→D
    ("B", "E", "S", "U"),   # U-turn at E, back onto E→B
])
def test_turn_ends_within_3_degrees_on_the_tape(start, goal, heading, turn):
    legs, _, _ = drive(f"start.node={start}", f"goal.node={goal}", f"goal.heading={heading}")
    assert [leg.kind for leg in legs] == ["edge", "turn"]
    leg = legs[1]
    assert leg.name == f"{turn} at {goal}" and leg.ok, leg.reason
    assert abs(leg.heading_error_deg) <= 3.0
    assert leg.aligned


def test_turn_without_tape_ahead_aims_at_the_crossing_axis():
    # west of D there is no tape, but the crossing D–E seen on the way gives the axis
    legs, _, _ = drive("goal.node=D", "goal.heading=W")
    leg = legs[-1]
    assert leg.kind == "turn" and leg.ok and leg.aligned is True
    assert abs(leg.heading_error_deg) <= 3.0


def test_turn_without_any_tape_keeps_the_odometry_turn():
    legs, _, _ = drive("goal.node=D", "goal.heading=W", "control.turn_to_crossing=false")
    leg = legs[-1]
    assert leg.kind == "turn" and leg.ok and leg.aligned is None
    assert abs(leg.heading_error_deg) <= 3.0


def test_same_seed_same_run_other_seed_differs():
    a, b, c = (drive("goal.node=D", f"sim.seed={s}")[1] for s in (5, 5, 6))
    assert a.samples == b.samples
    assert a.samples != c.samples


def test_lab_route_a_to_i():
    legs, _, ex = drive()
    assert [leg.kind for leg in legs] == ["edge", "edge", "turn", "edge", "edge"]
    assert all(leg.ok for leg in legs)
    edges = [leg for leg in legs if leg.kind == "edge"]
    assert max(leg.max_mm for leg in edges) <= 25.0
    assert all(abs(leg.stop_error_mm) <= 20.0 for leg in edges)
    end = ex.ground_truth.truth()
    ix, iy = ex.ground_truth.tape["I"]
    assert abs(end.x - ix) < 20.0 and abs(end.y - iy) < 20.0


def test_pause_and_resume_mid_edge():
    legs, scorer, ex = drive("goal.node=D", script=[(1.5, "pause"), (4.5, "resume")])
    [leg] = legs
    assert leg.ok, leg.reason
    assert leg.duration_s > 3.0 + 3.5
    assert abs(leg.stop_error_mm) <= 20.0 and leg.max_mm <= 25.0
    # it really stood still during the pause: zero set-points, the body at rest
    paused = [row for row in scorer.samples if 1.6 <= row[0] <= 4.4]
    assert paused and all(row[4:] == (0.0, 0.0, 0.0) for row in paused)
    assert max(r[2] for r in paused[10:]) - min(r[2] for r in paused[10:]) < 1.0
    assert any(e["event"] == "edge resumed" for e in ex.event_log)
