"""`gridbt replay`: reading traces back, the page's data, self-containment, the GIF."""

from __future__ import annotations

import json
from html.parser import HTMLParser

import pytest
from PIL import Image, ImageChops

from gridbt.cli import main as cli
from gridbt.telemetry.replay.gif import write_gif
from gridbt.telemetry.replay.page import page_data, render_page
from gridbt.telemetry.replay.run import event_text, load_trace, route_states
from tests.conftest import mission_path

DG = mission_path("lab_obstacle_dg")


@pytest.fixture
def dg_trace(dg_cli_run):
    """The trace of the lab obstacle mission (run once for the session, conftest)."""
    return dg_cli_run[3]


class References(HTMLParser):
    """Every attribute of the page that could load something, and every tag."""

    def __init__(self) -> None:
        super().__init__()
        self.refs: list[tuple[str, str, str]] = []
        self.tags: set[str] = set()

    def handle_starttag(self, tag, attrs):
        self.tags.add(tag)
        for name, value in attrs:
            if name in ("src", "href", "srcset", "data", "action", "poster", "background",
                        "xlink:href"):
                self.refs.append((tag, name, value or ""))


def test_page_is_one_file_with_no_external_reference(dg_trace):
    page = render_page(load_trace(dg_trace))
    parser = References()
    parser.feed(page)
    assert parser.refs == []
    assert not parser.tags & {"link", "img", "iframe", "object", "embed", "base", "source"}
    for needle in ("url(", "@import", "fetch(", "XMLHttpRequest", "WebSocket", "import("):
        assert needle not in page, needle
    # the only address in the page is the SVG namespace the script creates elements in
    assert page.count("http") == page.count('"http://www.w3.org/2000/svg"') == 1
    assert "__DATA__" not in page and "__JS__" not in page and "__CSS__" not in page


def test_page_data_follows_the_run_through_the_replan(dg_trace):
    run = load_trace(dg_trace)
    records = [json.loads(line) for line in dg_trace.read_text().splitlines()]
    data = page_data(run)
    assert len(data["ticks"]) == len(records)
    assert [r for _, r, _ in data["routes"]] == [["A", "D", "G", "H", "I"], ["D", "E", "F", "I"]]
    assert [re for _, _, re in data["routes"]] == [False, True]  # the second is a re-plan
    assert run.route_states_at(len(run.ticks) - 1) == ["abandoned", "current"]
    assert data["blocked"][0][1] == [["D", "G"], ["G", "D"]]
    assert len(data["trees"]) == 2  # the first tree and the one after the re-plan
    for tick in data["ticks"]:
        assert len(tick["st"]) == len(data["trees"][tick["tv"]])
    first, last = data["ticks"][0], data["ticks"][-1]
    assert first["a"] == "Follow line A→D" and last["s"] == "SUCCESS"
    names = [n["name"] for n in data["trees"][-1]]
    assert last["st"][names.index("At goal I?")] == "S"
    assert "Follow line D→E" in names and "Follow line D→G" not in names
    assert last["p"][:2] == pytest.approx(records[-1]["truth"], abs=0.05)
    kinds = [e[3].split(":")[0] for e in data["events"]]
    assert kinds.index("obstacle") < kinds.index("blocked") < kinds.index("replanned")


def test_a_trace_without_tree_keys_still_replays_with_its_mission(dg_trace, tmp_path):
    old = tmp_path / "old.jsonl"
    old.write_text("".join(
        json.dumps({k: v for k, v in json.loads(line).items()
                    if k not in ("tree", "tree_added", "tree_removed", "changes", "map")}) + "\n"
        for line in dg_trace.read_text().splitlines()))
    from gridbt.mission.loading import load_mission

    run = load_trace(old, load_mission(DG))
    data = page_data(run)
    assert data["trees"] == [[]] and data["map"]["nodes"]["A"] == [0.0, 0.0]
    assert len(data["routes"]) == 2


@pytest.mark.parametrize("content,needle", [
    ("", "empty trace"),
    ('{"t": 0, "tick": 1}\nnot json\n', ":2: not a JSON record"),
    ('{"name": "x"}\n', ":1: not a gridbt trace record"),
    ('{"t": 0, "tick": 1}\n', "has no map"),
])
def test_bad_traces_are_one_line_exit_2(tmp_path, capsys, content, needle):
    trace = tmp_path / "t.jsonl"
    trace.write_text(content)
    assert cli.main(["replay", str(trace), "-o", str(tmp_path / "r.html")]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "r.html").exists()


@pytest.mark.parametrize("args,needle", [
    ([], "nothing to write"),
    (["-o", "run.png"], "-o run.png: cannot write .png files (use .html, .htm, .gif)"),
    (["-o", "/nonexistent-dir/run.html"], "folder /nonexistent-dir does not exist"),
    (["--mcap", "/nonexistent-dir/run.mcap"], "folder /nonexistent-dir does not exist"),
])
def test_bad_outputs_are_exit_2(dg_trace, capsys, args, needle):
    assert cli.main(["replay", str(dg_trace), *args]) == 2
    assert needle in capsys.readouterr().err


def test_missing_trace_is_exit_2(tmp_path, capsys):
    assert cli.main(["replay", str(tmp_path / "nope.jsonl"), "-o", "x.html"]) == 2
    assert "file not found" in capsys.readouterr().err


def test_cli_writes_the_page(dg_trace, tmp_path, capsys):
    out = tmp_path / "run.html"
    assert cli.main(["replay", str(dg_trace), "-o", str(out)]) == 0
    assert out.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    assert f"wrote {out}" in capsys.readouterr().err


def test_gif_frames_show_the_robot_moving(dg_trace, tmp_path):
    out = tmp_path / "run.gif"
    assert write_gif(load_trace(dg_trace), out, max_frames=5, dpi=50) == 5
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 5
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(im.convert("RGB"))
    for a, b in zip(frames, frames[1:]):
        assert ImageChops.difference(a, b).getbbox() is not None  # each frame differs


def test_event_text_reads_like_a_log_line():
    assert event_text({"event": "blocked", "t": 1.0, "edge": ["D", "G"],
                       "blocked": [["D", "G"], ["G", "D"]]}) == \
        "blocked: edge D→G, blocked D→G, G→D"
    assert event_text({"event": "paused", "t": 2.0}) == "paused"


@pytest.mark.slow
def test_cli_writes_a_readme_sized_gif(dg_trace, tmp_path, capsys):
    out = tmp_path / "run.gif"
    assert cli.main(["replay", str(dg_trace), "-o", str(out)]) == 0
    assert "frames)" in capsys.readouterr().err
    with Image.open(out) as im:
        assert im.format == "GIF" and 60 <= im.n_frames <= 90
        assert max(im.size) <= 400 and out.stat().st_size < 1_000_000


def test_a_robot_trace_shows_odometry(dg_trace, tmp_path):
    """On the robot there is no ground truth: the page puts the robot where odometry says."""
    robot = tmp_path / "robot.jsonl"
    lines = []
    for k, line in enumerate(dg_trace.read_text().splitlines()):
        rec = {key: v for key, v in json.loads(line).items()
               if key not in ("truth", "truth_phi_deg")}
        if k == 0:
            rec["map"] = {**rec["map"], "pose": "odometry"}
        lines.append(json.dumps(rec) + "\n")
    robot.write_text("".join(lines))
    data = page_data(load_trace(robot))
    assert data["map"]["pose"] == "odometry"
    for tick in data["ticks"]:
        assert tick["p"] == tick["o"]
    assert data["ticks"][-1]["p"][:2] != data["ticks"][0]["p"][:2]


@pytest.mark.parametrize("replanned,states", [
    ([], []),
    ([False], ["current"]),
    ([False, True], ["abandoned", "current"]),
    # a stop mission: leg 1 planned, leg 2 planned then re-planned twice, leg 3 planned
    ([False, False, True, True, False], ["done", "abandoned", "abandoned", "done", "current"]),
])
def test_route_states_tell_a_finished_leg_from_an_abandoned_plan(replanned, states):
    assert route_states(replanned) == states


def test_a_stop_missions_earlier_legs_are_done_not_abandoned(tmp_path, capsys):
    """lab_three_stops: C, then G, then A, no re-plan: its page, GIF and MCAP scene draw the
    first two legs as done, none as abandoned."""
    trace = tmp_path / "stops.jsonl"
    assert cli.main(["run", str(mission_path("lab_three_stops")), "--trace", str(trace),
                     "--json"]) == 0
    capsys.readouterr()
    run = load_trace(trace)
    assert [r[-1] for _, r in run.routes] == ["C", "G", "A"]
    assert run.route_states_at(len(run.ticks) - 1) == ["done", "done", "current"]
    assert [re for _, _, re in page_data(run)["routes"]] == [False, False, False]
    # mid-way, the leg being driven is current and only the finished one is done
    second = next(j for j, r in run.routes if r[-1] == "G")
    assert run.route_states_at(second) == ["done", "current"]
