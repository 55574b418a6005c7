"""Nav2 route graphs: `gridbt grid import` / `export` against a graph written here by hand
the way Nav2's route server reads it (GeoJSON FeatureCollection, metres, Point nodes with
`id`, MultiLineString edges with `id`/`startid`/`endid`/`cost`, one feature per
direction, `metadata.speed_limit` in percent, node `operations` with `stop`/`wait_for`).
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest
import yaml

from gridbt.app.runner import RunOptions, run_mission
from gridbt.cli.main import main
from gridbt.mission.loading import load_mission
from gridbt.world.grid import Grid
from gridbt.world.gridfile import load_grid
from tests.conftest import MISSIONS

LAB_GRID = MISSIONS / "grids" / "lab3x3.yaml"

# The lab's weights (row = from, column = to), A..I = ids 0..8 in reading order from the
# south-west; written here again as Nav2 edge costs.
LAB_COSTS = {
    (0, 1): 2, (0, 3): 3, (1, 0): 9, (1, 2): 5, (1, 4): 4, (2, 1): 9, (2, 5): 1,
    (3, 0): 9, (3, 4): 2, (3, 6): 1, (4, 1): 8, (4, 3): 9, (4, 5): 3, (4, 7): 4,
    (5, 2): 9, (5, 4): 9, (5, 8): 1, (6, 3): 9, (6, 7): 1, (7, 4): 9, (7, 6): 1,
    (7, 8): 2, (8, 5): 8, (8, 7): 7,
}


def nav2_graph() -> dict:
    """A 3×3 route graph 1 m apart as Nav2 writes one, built feature by feature."""
    features = []
    for i in range(9):
        props: dict = {"id": i, "frame": "map"}
        if i == 0:   # Nav2's sample graph carries a region here: not gridbt's business
            props["metadata"] = {"region": {"class_type": "living_room"}}
        if i == 6:   # wait 1.5 s whenever the robot reaches node 6 (G)
            props["operations"] = {"stop": {"type": "stop", "trigger": "NODE",
                                            "metadata": {"wait_for": 1.5}}}
        features.append({"type": "Feature", "properties": props,
                         "geometry": {"type": "Point",
                                      "coordinates": [float(i % 3), float(i // 3)]}})
    for k, ((a, b), cost) in enumerate(sorted(LAB_COSTS.items())):
        props = {"id": 9 + k, "startid": a, "endid": b, "cost": float(cost),
                 "overridable": True}
        if (a, b) == (6, 7):   # G→H at half the maximum speed
            props["metadata"] = {"speed_limit": 50.0}
        if (a, b) == (0, 1):
            props["operations"] = {"open_door": {"type": "open_door", "trigger": "ON_ENTER",
                                                 "metadata": {"door_id": 54}}}
        features.append({"type": "Feature", "properties": props,
                         "geometry": {"type": "MultiLineString"}})
    return {"type": "FeatureCollection", "name": "graph",
            "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::3857"}},
            "features": features}


def write_json(path: Path, obj: object) -> str:
    path.write_text(json.dumps(obj, indent=2))
    return str(path)


def edges_of(grid: Grid) -> dict[tuple[str, str], tuple]:
    """Every edge with what gridbt keeps of it: weight (cost), length, rules."""
    return {(e.src, e.dst): (float(grid.cost[grid.edge_id(grid.index[e.src],
                                                           grid.index[e.dst])]),
                             e.length_mm, grid.rule(e.src, e.dst)) for e in grid.edges()}


# ----- import ---------------------------------------------------------------------------------
def test_a_nav2_graph_imports_into_the_lab_grid(tmp_path, capsys):
    src = write_json(tmp_path / "lab.geojson", nav2_graph())
    out = tmp_path / "lab.yaml"
    assert main(["grid", "import", src, "-o", str(out)]) == 0
    text = capsys.readouterr().out
    # what gridbt does not use is named, with where it was found
    assert "left out: node metadata 'region': node 0" in text
    assert "left out: edge property 'overridable': edge 9, edge 10" in text and "24 in all" in text
    assert "left out: edge operation 'open_door'" in text
    grid = load_grid(out)
    lab = load_grid(LAB_GRID)
    names = [f"n{i}" for i in range(9)]
    assert list(grid.names) == names
    assert grid.xy.tolist() == lab.xy.tolist()               # metres → mm
    renamed = {(names[lab.index[a]], names[lab.index[b]]): w[0] for (a, b), w in
               edges_of(lab).items()}
    assert {k: v[0] for k, v in edges_of(grid).items()} == renamed   # Nav2 cost = weight
    assert grid.rule("n6", "n7").speed_limit_pct == 50
    assert grid.edge_speed_mm_s("n6", "n7", 200.0) == 100.0
    assert grid.node_actions == {"n6": [{"use": "wait", "args": {"seconds": 1.5}}]}


def test_names_lengths_and_defaults(tmp_path, capsys):
    g = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [0, 0]},
         "properties": {"id": 3, "metadata": {"name": "home"}}},
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [0, 2.5]},
         "properties": {"id": 7}},
        {"type": "Feature", "geometry": {"type": "LineString", "coordinates": []},
         "properties": {"id": 1, "startid": 3, "endid": 7, "cost": 0,
                        "metadata": {"abs_speed_limit": 0.15, "penalty": 2, "class": "ramp"}}},
        {"type": "Feature", "geometry": {"type": "MultiLineString"},
         "properties": {"id": 2, "startid": 7, "endid": 3}},
    ]}
    out = tmp_path / "g.yaml"
    assert main(["grid", "import", write_json(tmp_path / "g.geojson", g), "-o", str(out),
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"output": str(out), "nodes": 2, "edges": 2,
                                                   "dropped": []}
    grid = load_grid(out)
    assert list(grid.names) == ["home", "n7"] and grid.position("n7") == (0.0, 2500.0)
    # no cost (or 0): the length in metres, as Nav2's distance scorer
    assert float(grid.cost[0]) == 2.5 == float(grid.cost[1])
    rule = grid.rule("home", "n7")
    assert (rule.speed_limit_mm_s, rule.penalty, rule.edge_class) == (150.0, 2.0, "ramp")
    assert grid.edge("home", "n7").weight == 4.5           # cost + penalty
    assert grid.name == "g"                                 # from the output file


def test_the_imported_graph_plans_and_runs_like_the_lab_grid(tmp_path, capsys):
    src = write_json(tmp_path / "lab.geojson", nav2_graph())
    assert main(["grid", "import", src, "-o", str(tmp_path / "lab.yaml")]) == 0
    capsys.readouterr()
    # Nav2's speed_limit is a percentage of the cruise speed: 50 % of 200 mm/s on n6→n7
    (tmp_path / "m.yaml").write_text("name: nav2\ngrid: lab.yaml\n"
                                     "start: {node: n0, heading: N}\ngoal: {node: n8}\n"
                                     "control: {speed_mm_s: 200}\n")
    assert main(["plan", str(tmp_path / "m.yaml"), "--json"]) == 0
    nav2 = json.loads(capsys.readouterr().out)
    assert main(["plan", str(MISSIONS / "lab_a_to_i.yaml"), "--json"]) == 0
    lab = json.loads(capsys.readouterr().out)
    assert nav2["route"] == ["n0", "n3", "n6", "n7", "n8"] and lab["route"] == list("ADGHI")
    assert (nav2["cost"], nav2["motions"]) == (lab["cost"], lab["motions"]) == (7.0, list("SSRSS"))
    trace = tmp_path / "t.jsonl"
    summary, _ = run_mission(load_mission(tmp_path / "m.yaml"), RunOptions(trace=str(trace)))
    assert summary.status == "SUCCESS" and summary.final_node == "n8"
    recs = [json.loads(line) for line in trace.read_text().splitlines()]
    events = [e for r in recs for e in r.get("events", [])]
    waits = [e for e in events if e["event"] == "wait done"]
    assert len(waits) == 1 and waits[0]["waited_s"] == pytest.approx(1.5, abs=0.06)
    # the stop operation ran at n6 (G), before the turn there
    assert any(e["event"] == "node actions" and e["node"] == "n6" for e in events)
    slow = [math.hypot(*r["setpoint"][:2]) for r in recs if r["edge"] == ["n6", "n7"]]
    assert slow and max(slow) <= 100.01
    assert max(math.hypot(*r["setpoint"][:2]) for r in recs if r["edge"] == ["n0", "n3"]) > 190


# ----- export, and back -------------------------------------------------------------------------
def test_export_then_import_is_the_identity(tmp_path, capsys):
    src = write_json(tmp_path / "lab.geojson", nav2_graph())
    first = tmp_path / "first.yaml"
    assert main(["grid", "import", src, "-o", str(first)]) == 0
    capsys.readouterr()
    # a grid with every rule and action gridbt has, too
    rich = tmp_path / "rich.yaml"
    rich.write_text(yaml.safe_dump({
        "name": "rich", "nodes": {"A": [0, 0], "B": [1500, 0], "C": [1500, 1000.5]},
        "edge_classes": {"door": {"speed_limit_mm_s": 80}},
        "edges": [["A", "B", 2, {"both": True, "speed_limit_pct": 40, "penalty": 1.5}],
                  ["B", "C", 1, {"class": "door", "length_mm": 1200}],
                  ["C", "B", 3, {"closed": True, "speed_limit_mm_s": 120}]],
        "at_nodes": {"B": [{"use": "wait", "args": {"seconds": 2}},
                           {"use": "snapshot", "args": {"path": "b.png"}},
                           {"use": "signal", "args": {"output": 3, "pulse_s": 0.2}}]}}))
    for path in (first, rich):
        geo = tmp_path / f"{path.stem}.geojson"
        again = tmp_path / f"{path.stem}_again.yaml"
        assert main(["grid", "export", str(path), "-o", str(geo)]) == 0
        assert main(["grid", "import", str(geo), "-o", str(again)]) == 0
        out = capsys.readouterr().out
        assert "left out" not in out, out
        a, b = load_grid(path), load_grid(again)
        assert list(a.names) == list(b.names) and a.xy.tolist() == b.xy.tolist()
        assert edges_of(a) == edges_of(b)
        assert a.node_actions == b.node_actions
        obj = json.loads(geo.read_text())
        ids = [f["properties"]["id"] for f in obj["features"]]
        assert len(ids) == len(set(ids))                    # unique over nodes and edges
    geo = json.loads((tmp_path / "rich.geojson").read_text())
    edge = next(f["properties"] for f in geo["features"]
                if f["properties"].get("startid") == 0 and f["properties"].get("endid") == 1)
    assert edge["cost"] == 2 and edge["metadata"] == {"speed_limit": 40, "penalty": 1.5}
    node_b = geo["features"][1]
    assert node_b["geometry"]["coordinates"] == [1.5, 0.0]
    assert node_b["properties"]["metadata"] == {"name": "B"}
    assert node_b["properties"]["operations"]["stop"] == {
        "type": "stop", "trigger": "NODE", "metadata": {"wait_for": 2.0}}


def test_diagonal_edges_import_plan_and_export_but_do_not_drive(tmp_path, capsys):
    g = nav2_graph()
    g["features"].append({"type": "Feature", "geometry": {"type": "MultiLineString"},
                          "properties": {"id": 40, "startid": 0, "endid": 4, "cost": 0.5}})
    src = write_json(tmp_path / "d.geojson", g)
    assert main(["grid", "import", src, "-o", str(tmp_path / "d.yaml")]) == 0
    (tmp_path / "m.yaml").write_text("name: d\ngrid: d.yaml\n"
                                     "start: {node: n0, heading: N}\ngoal: {node: n8}\n")
    capsys.readouterr()
    assert main(["plan", str(tmp_path / "m.yaml")]) == 0
    out = capsys.readouterr().out
    assert "route n0 n4 n5 n8  cost 4.5" in out and "edge n0→n4 runs at 45°" in out
    assert main(["run", str(tmp_path / "m.yaml"), "--no-display"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "diagonal edges cannot be driven" in err
    assert main(["grid", "export", str(tmp_path / "d.yaml"), "-o", str(tmp_path / "e.json")]) == 0


# ----- malformed input -----------------------------------------------------------------------
def broken(change) -> dict:
    g = copy.deepcopy(nav2_graph())
    change(g)
    return g


def _node(g, i):
    return g["features"][i]["properties"]


MALFORMED = [
    ("not a FeatureCollection", lambda g: g.update(type="Feature"),
     "type: not a GeoJSON FeatureCollection (type 'Feature')"),
    ("features not a list", lambda g: g.update(features={}), "features: expected a list"),
    ("node without id", lambda g: _node(g, 2).pop("id"),
     "features[2].properties.id: a node needs an id"),
    ("edge without id", lambda g: _node(g, 9).pop("id"),
     "features[9].properties.id: an edge needs an id"),
    ("id not a number", lambda g: _node(g, 2).update(id="two"),
     "features[2].properties.id: an id must be a whole number ≥ 0, got 'two'"),
    ("duplicate node ids", lambda g: _node(g, 2).update(id=1),
     "features[2].properties.id: duplicate id 1 (also features[1]"),
    ("edge id taken by a node", lambda g: _node(g, 9).update(id=4),
     "features[9].properties.id: duplicate id 4 (also features[4]"),
    ("edge to an unknown node", lambda g: _node(g, 10).update(endid=99),
     "features[10].properties.endid: edge 10: endid 99 is not the id of a node"),
    ("edge without startid", lambda g: _node(g, 10).pop("startid"),
     "features[10].properties.startid: edge 10 needs a startid"),
    ("edge to itself", lambda g: _node(g, 10).update(endid=0),
     "features[10]: edge 10 runs from node 0 to itself"),
    ("duplicate edge", lambda g: _node(g, 10).update(endid=1),
     "features[10]: duplicate edge n0→n1 (also features[9])"),
    ("negative cost", lambda g: _node(g, 10).update(cost=-1),
     "features[10].properties.cost: edge 10: cost must be ≥ 0"),
    ("speed limit over 100 %", lambda g: _node(g, 10).update(metadata={"speed_limit": 150}),
     "features[10].properties.metadata.speed_limit: edge 10: a percentage"),
    ("node without coordinates", lambda g: g["features"][3]["geometry"].pop("coordinates"),
     "features[3].geometry.coordinates: node 3: expected [x, y] in metres"),
    ("feature without properties", lambda g: g["features"][3].pop("properties"),
     "features[3].properties: the properties must be an object"),
    ("no nodes", lambda g: g.update(features=g["features"][9:]),
     "features: no nodes"),
]


@pytest.mark.parametrize(("case", "change", "message"), MALFORMED, ids=[c[0] for c in MALFORMED])
def test_malformed_geojson_is_exit_2_with_one_line(tmp_path, capsys, case, change, message):
    src = write_json(tmp_path / "bad.geojson", broken(change))
    out = tmp_path / "out.yaml"
    assert main(["grid", "import", src, "-o", str(out)]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err.count("\n") == 1 and "Traceback" not in cap.err
    assert f"{src}: {message}" in cap.err, cap.err
    assert not out.exists()


@pytest.mark.parametrize(("text", "argv_tail", "message"), [
    ('{"type": "FeatureCollection", "features": [', [], "not JSON: Expecting value at line 1"),
    ("[1, 2]", [], "a route graph must be an object"),
    (None, [], "file not found"),
    ('{"type": "FeatureCollection", "features": []}', ["-o", "/nonexistent/x.yaml"],
     "-o /nonexistent/x.yaml: folder /nonexistent does not exist"),
    ('{"type": "FeatureCollection", "features": []}', ["-o", "{tmp}/x.txt"],
     "cannot write .txt files"),
])
def test_unreadable_input_and_bad_outputs(tmp_path, capsys, text, argv_tail, message):
    src = tmp_path / "in.geojson"
    if text is not None:
        src.write_text(text)
    tail = ([a.replace("{tmp}", str(tmp_path)) for a in argv_tail]
            or ["-o", str(tmp_path / "o.yaml")])
    assert main(["grid", "import", str(src), *tail]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err


def test_export_of_a_bad_grid_is_exit_2(tmp_path, capsys):
    (tmp_path / "g.yaml").write_text("name: g\nlayout: {rows: 0, cols: 2}\n")
    out = str(tmp_path / "g.geojson")
    assert main(["grid", "export", str(tmp_path / "g.yaml"), "-o", out]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "layout.rows" in err


def test_import_refuses_a_device_and_a_deep_file_in_one_line(tmp_path, capsys):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000)
    for src, needle in (("/dev/zero", "not a regular file"), (str(deep), "nested too deeply")):
        assert main(["grid", "import", src, "-o", str(tmp_path / "g.yaml")]) == 2
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1
    assert not (tmp_path / "g.yaml").exists()
