"""`gridbt run --mcap` and `gridbt replay --mcap`, read back with the independent `mcap` reader."""

from __future__ import annotations

import json
from collections import defaultdict

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader

from gridbt.cli import main as cli
from gridbt.telemetry.recording import TOPICS, parse_listen
from gridbt.telemetry.trace import TreeState
from tests import foxglove_wire as wire
from tests.conftest import mission_path

DG = mission_path("lab_obstacle_dg")


def read_mcap(path):
    """topic -> [(schema name, schema encoding, log time, publish data)], in file order."""
    out = defaultdict(list)
    order = []
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for schema, channel, msg in reader.iter_messages(log_time_order=False):
            out[channel.topic].append((schema.name, schema.encoding, msg.log_time, msg.data))
            order.append(msg.log_time)
        summary = reader.get_summary()
    schemas = {s.name: s for s in summary.schemas.values()}
    return out, order, schemas


@pytest.fixture
def dg_run(dg_cli_run):
    """The lab obstacle mission run once with --mcap and --trace (conftest)."""
    return dg_cli_run


def test_run_mcap_has_every_channel_one_pose_per_tick_and_monotonic_times(dg_run):
    summary, records, mcap, _ = dg_run
    topics, order, schemas = read_mcap(mcap)
    assert set(topics) == set(TOPICS)
    for topic, msgs in topics.items():
        assert {m[0] for m in msgs} == {TOPICS[topic]}, topic
        assert {m[1] for m in msgs} == {"jsonschema" if topic == "/tree" else "protobuf"}
        times = [m[2] for m in msgs]
        assert times == sorted(times), f"{topic}: log times go backwards"
    assert order == sorted(order)  # the file as a whole is in time order
    ticks = summary["ticks"]
    assert len(topics["/robot/pose"]) == len(topics["/robot/odometry"]) == ticks
    assert ticks == len(records)
    # /tree when a status or the tree changed: the latest message holds until the next
    changed = [r for r in records if {"tree", "tree_added", "tree_removed", "changes"} & set(r)]
    assert [m[2] for m in topics["/tree"]] == [round(r["t"] * 1e9) for r in changed]
    assert [json.loads(m[3])["tick"] for m in topics["/tree"]] == [r["tick"] for r in changed]
    # field numbers the decoder below uses are the ones in the file's own schema
    assert wire.descriptor_fields(schemas["foxglove.PoseInFrame"].data, "PoseInFrame") == {
        "timestamp": 1, "frame_id": 2, "pose": 3}
    assert wire.descriptor_fields(schemas["foxglove.Log"].data, "Log")["message"] == 3


def test_poses_are_the_trace_ground_truth_on_the_run_clock(dg_run):
    _, records, mcap, _ = dg_run
    topics, _, _ = read_mcap(mcap)
    for rec, (_, _, log_time, data) in zip(records, topics["/robot/pose"]):
        p = wire.pose_in_frame(data)
        assert log_time == round(rec["t"] * 1e9)
        assert p["t"] == pytest.approx(rec["t"], abs=1e-6) and p["frame_id"] == "world"
        assert p["x"] * 1000 == pytest.approx(rec["truth"][0], abs=0.01)
        assert p["y"] * 1000 == pytest.approx(rec["truth"][1], abs=0.01)
        assert (p["yaw_deg"] - rec["truth_phi_deg"] + 180) % 360 - 180 == pytest.approx(0,
                                                                                   abs=0.01)
    odom = [wire.pose_in_frame(m[3]) for m in topics["/robot/odometry"]]
    assert [round(o["x"] * 1000, 2) for o in odom] == [r["sensors"]["odom"][0] for r in records]


def test_events_carry_the_replan_and_the_tree_its_statuses(dg_run):
    _, records, mcap, _ = dg_run
    topics, _, _ = read_mcap(mcap)
    logs = [wire.log(m[3]) for m in topics["/events"]]
    replans = [e for e in logs if e["message"].startswith("replanned")]
    assert len(replans) == 1 and "D→E→F→I" in replans[0]["message"]
    assert replans[0]["level"] == 3 and replans[0]["name"] == "gridbt"  # LogLevel WARNING
    assert any(e["message"].startswith("blocked") for e in logs)
    trace_events = [e for r in records for e in r.get("events", [])]
    assert len(logs) == len(trace_events)
    state, by_tick = TreeState(), {}
    for r in records:
        state.apply(r)
        by_tick[r["tick"]] = state.snapshot()
    for m in topics["/tree"]:
        msg = json.loads(m[3])
        assert msg["nodes"] == by_tick[msg["tick"]]
    last = json.loads(topics["/tree"][-1][3])
    assert last["status"] == "SUCCESS" and last["tick"] == records[-1]["tick"]
    names = {n["name"]: n["status"] for n in last["nodes"]}
    assert names["Follow line F→I"] == "SUCCESS" and "Follow line D→G" not in names


def test_camera_frames_decode_and_line_points_annotate_them(dg_run):
    _, _, mcap, _ = dg_run
    topics, _, _ = read_mcap(mcap)
    images = topics["/camera/image"]
    assert len(images) > 50
    f = wire.fields(images[10][3])
    assert wire.text(f, 3) == "jpeg" and wire.text(f, 4) == "camera"
    img = cv2.imdecode(np.frombuffer(f[2][0], np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (120, 160, 3)
    red = (img[:, :, 2].astype(int) - img[:, :, 1]) > 60
    assert red.sum() > 100  # the tape is in the picture
    stamps = {wire.stamp_s(wire.fields(m[3])[1][0]) for m in images}
    annotated = [wire.fields(m[3]) for m in topics["/camera/line"]]
    assert len(annotated) == len(images)  # one annotation per frame (empty when lost)
    with_line = [a for a in annotated if a.get(2)]
    assert len(with_line) >= len(images) * 0.6
    ann_stamps = {wire.stamp_s(wire.fields(a[2][0])[1][0]) for a in with_line}
    assert ann_stamps <= stamps  # drawn on the frame they came from
    pts = wire.fields(with_line[5][2][0])
    assert pts[2][0] == 3  # LINE_STRIP
    us = [wire.double(wire.fields(p), 1) for p in pts[3]]
    assert len(us) == 2 and all(0 <= u <= 160 for u in us)


def test_grid_scene_has_the_map_and_redraws_on_the_replan(dg_run):
    _, _, mcap, _ = dg_run
    topics, _, _ = read_mcap(mcap)
    scenes = [wire.fields(m[3]) for m in topics["/grid"]]
    assert 2 <= len(scenes) <= 6  # on change only, not every tick
    ids = [wire.text(wire.fields(e), 3) for e in scenes[0][2]]
    assert ids == ["tape", "nodes", "routes", "blocked", "obstacles"]
    frames = {wire.text(wire.fields(e), 2) for s in scenes for e in s[2]}
    assert frames == {"world"}


def test_replay_writes_mcap_from_an_old_trace_given_the_mission(dg_run, tmp_path):
    _, records, _, _ = dg_run
    old = tmp_path / "old.jsonl"
    new_keys = {"tree", "tree_added", "tree_removed", "changes", "map", "truth_phi_deg"}
    old.write_text("".join(json.dumps({k: v for k, v in r.items() if k not in new_keys}) + "\n"
                           for r in records))
    out = tmp_path / "old.mcap"
    assert cli.main(["replay", str(old), "--mcap", str(out)]) == 2  # no map: needs --mission
    assert not out.exists()
    assert cli.main(["replay", str(old), "--mcap", str(out), "--mission", DG]) == 0
    topics, order, _ = read_mcap(out)
    assert len(topics["/robot/pose"]) == len(records) and order == sorted(order)
    assert "/camera/image" not in topics  # a trace has no pictures
    assert any(wire.log(m[3])["message"].startswith("replanned") for m in topics["/events"])


@pytest.mark.parametrize("text,expect", [
    ("8765", ("127.0.0.1", 8765)), ("127.0.0.1:0", ("127.0.0.1", 0)),
    ("0.0.0.0:9000", ("0.0.0.0", 9000)), ("[::1]:8765", ("::1", 8765)),
    ("localhost:8765", ("127.0.0.1", 8765)),
])
def test_listen_address(text, expect):
    assert parse_listen(text) == expect


@pytest.mark.parametrize("args,needle", [
    (["--foxglove", "robot.local:8765"], "not an IP address"),
    (["--foxglove", "127.0.0.1:http"], "not a port"),
    (["--foxglove", "70000"], "not a port"),
    (["--mcap", "/nonexistent-dir/run.mcap"], "no such directory"),
])
def test_bad_recording_flags_are_exit_2_before_anything_moves(args, needle, capsys):
    assert cli.main(["run", mission_path("lab_a_to_i"), *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and err.count("\n") == 1


def test_a_run_that_never_starts_leaves_no_mcap(tmp_path, capsys):
    out = tmp_path / "run.mcap"
    rc = cli.main(["run", mission_path("lab_a_to_i"), "--mcap", str(out),
                   "--trace", "/nonexistent-dir/t.jsonl"])
    assert rc == 2 and not out.exists()


def test_on_the_robot_the_pose_is_odometry(dg_run, tmp_path):
    _, records, _, _ = dg_run
    robot = tmp_path / "robot.jsonl"
    out = []
    for k, rec in enumerate(records):
        rec = {key: v for key, v in rec.items() if key not in ("truth", "truth_phi_deg")}
        if k == 0:
            rec["map"] = {**rec["map"], "pose": "odometry"}
        out.append(json.dumps(rec) + "\n")
    robot.write_text("".join(out))
    mcap = tmp_path / "robot.mcap"
    assert cli.main(["replay", str(robot), "--mcap", str(mcap)]) == 0
    topics, _, _ = read_mcap(mcap)
    poses = [m[3] for m in topics["/robot/pose"]]
    assert poses == [m[3] for m in topics["/robot/odometry"]] and len(poses) == len(records)
    p = wire.pose_in_frame(poses[-1])
    assert p["x"] * 1000 == pytest.approx(records[-1]["sensors"]["odom"][0], abs=0.01)


def test_a_stop_missions_finished_legs_are_not_drawn_abandoned(tmp_path, capsys):
    """lab_three_stops (C, G, A; no re-plan): the last /grid scene draws the first two legs
    as finished (blue, faint) and the leg being driven as current, none orange.

    Decoded by hand from foxglove's published schemas: SceneUpdate.entities = 2,
    SceneEntity.id = 3, .lines = 11, LinePrimitive.color = 6, Color r, g, b, a = 1..4."""
    mcap = tmp_path / "stops.mcap"
    assert cli.main(["run", str(mission_path("lab_three_stops")), "--mcap", str(mcap),
                     "--json"]) == 0
    capsys.readouterr()
    topics, _, _ = read_mcap(mcap)
    last = wire.fields(topics["/grid"][-1][3])
    routes = next(wire.fields(e) for e in last[2] if wire.text(wire.fields(e), 3) == "routes")
    colours = [wire.fields(wire.fields(line)[6][0]) for line in routes[11]]
    rgba = [tuple(round(wire.double(c, k), 2) for k in (1, 2, 3, 4)) for c in colours]
    assert rgba == [(0.12, 0.47, 0.71, 0.3), (0.12, 0.47, 0.71, 0.3), (0.12, 0.47, 0.71, 0.6)]
