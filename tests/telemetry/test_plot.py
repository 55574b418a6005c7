"""`gridbt run --plot`: a complete legend off the grid, labels apart, abandoned routes as such,
and the time panel with speed, cross-track and events."""

from __future__ import annotations

import itertools
import math

import matplotlib.pyplot as plt
import py_trees
import pytest

from gridbt.app.runner import RunOptions, run_mission, run_picture
from gridbt.mission.loading import load_mission
from gridbt.telemetry.plot import figure_run, time_marks
from tests.conftest import mission_path


def run(path: str):
    py_trees.blackboard.Blackboard.clear()
    mission = load_mission(path)
    summary, ex = run_mission(mission, RunOptions())
    return summary, ex, run_picture(mission, ex, truth=True)


@pytest.fixture(scope="module")
def replanned():
    summary, ex, pic = run(mission_path("lab_obstacle_dg"))
    assert summary.status == "SUCCESS" and summary.replans == 1
    fig = figure_run(pic)
    yield ex, pic, fig
    plt.close(fig)


def legend_texts(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_executive_series_are_aligned_with_time(replanned):
    ex, pic, _ = replanned
    n = len(ex.times)
    assert n == ex.ticks
    gt = ex.ground_truth
    assert len(ex.speed_mm_s) == len(ex.setpoint_mm_s) == len(gt.cross_track_at) == n
    assert len(ex.line_offset_mm) == n
    on_edge = [d for d in gt.cross_track_at if not math.isnan(d)]
    assert on_edge == gt.cross_track                 # the same samples the summary uses
    assert max(ex.speed_mm_s) > 150 and min(ex.speed_mm_s) < 5


def test_legend_is_complete_and_off_the_grid(replanned):
    _, _, fig = replanned
    ax = fig.axes[0]
    assert legend_texts(ax) == [
        "tape (grid edge)", "blocked edge", "obstacle", "planned route", "abandoned route",
        "driven (ground truth)", "start A", "goal I", "event (time, what)"]
    r = fig.canvas.get_renderer()
    assert ax.get_legend().get_window_extent(r).x0 >= ax.get_window_extent(r).x1


def test_labels_do_not_overlap(replanned):
    _, _, fig = replanned
    ax = fig.axes[0]
    r = fig.canvas.get_renderer()
    boxes = [(t.get_text(), t.get_window_extent(r)) for t in ax.texts]
    names = {t for t, _ in boxes}
    assert set("ABCDEFGHI") <= names
    events = [t for t in names if " s " in t]
    assert len(events) == 1 and "obstacle D–G" in events[0] and "blocked D–G" in events[0]
    legend = ax.get_legend().get_window_extent(r)
    inside = ax.get_window_extent(r)
    for (ta, a), (tb, b) in itertools.combinations(boxes, 2):
        assert not a.overlaps(b), (ta, tb)
    for t, b in boxes:
        assert not b.overlaps(legend), t
        assert inside.x0 <= b.x0 and b.x1 <= inside.x1 and inside.y0 <= b.y0, t


def test_abandoned_routes_are_drawn_dashed(replanned):
    _, pic, fig = replanned
    ax = fig.axes[0]
    dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
    solid_routes = [ln for ln in ax.get_lines() if ln.get_linewidth() == 6]
    assert len(dashed) == 1 and list(dashed[0].get_xdata()) == [0, 0, 0, 1000, 2000]
    assert len(solid_routes) == 1 and pic.routes[-1] == ["D", "E", "F", "I"]


def test_a_last_plan_given_up_is_abandoned_too():
    summary, _, pic = run(mission_path("lab_boxed_in"))
    assert summary.reason == "no route" and len(pic.routes) == 2 and pic.last_abandoned
    fig = figure_run(pic)
    texts = legend_texts(fig.axes[0])
    plt.close(fig)
    assert "planned route" not in texts and "abandoned routes" in texts


def test_time_panel_speed_cross_track_and_events(replanned):
    ex, pic, fig = replanned
    tx = fig.axes[1]
    speed, setpoint = tx.get_lines()[:2]
    assert list(speed.get_ydata()) == ex.speed_mm_s
    assert list(setpoint.get_ydata()) == ex.setpoint_mm_s
    ct = [a for a in fig.axes[2:] if a.get_ylabel() == "cross-track (mm)"]
    assert ct and ct[0].get_lines()[0].get_label() == "cross-track (ground truth)"
    marks = time_marks(pic)
    assert [m[1] for m in marks] == ["obstacle D–G", "blocked D–G", "re-planned"]
    vlines = [ln for ln in tx.get_lines() if ln.get_linestyle() == ":"]
    assert [ln.get_xdata()[0] for ln in vlines] == [t for t, _ in marks]
    r = fig.canvas.get_renderer()
    labels = [t.get_window_extent(r) for t in tx.texts]
    assert len(labels) == 3
    for a, b in itertools.combinations(labels, 2):
        assert not a.overlaps(b)
