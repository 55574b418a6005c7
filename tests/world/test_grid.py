"""Grid: layout naming and positions, weight matrices, node/edge files, blocking and views."""

from pathlib import Path

import numpy as np
import pytest

from gridbt.errors import ConfigError, InputError
from gridbt.world.grid import Grid, layout_names
from gridbt.world.gridfile import grid_from_data, load_grid

LAB_GRID = Path(__file__).resolve().parents[2] / "missions" / "grids" / "lab3x3.yaml"
LAB_MATRIX = [
    [0, 2, 0, 3, 0, 0, 0, 0, 0],
    [9, 0, 5, 0, 4, 0, 0, 0, 0],
    [0, 9, 0, 0, 0, 1, 0, 0, 0],
    [9, 0, 0, 0, 2, 0, 1, 0, 0],
    [0, 8, 0, 9, 0, 3, 0, 4, 0],
    [0, 0, 9, 0, 9, 0, 0, 0, 1],
    [0, 0, 0, 9, 0, 0, 0, 1, 0],
    [0, 0, 0, 0, 9, 0, 1, 0, 2],
    [0, 0, 0, 0, 0, 8, 0, 7, 0],
]


def test_lab_file_has_the_spec_matrix():
    g = load_grid(LAB_GRID)
    assert g.name == "lab3x3" and g.names == list("ABCDEFGHI")
    m = np.zeros((9, 9))
    for e in g.edges():
        m[g.index[e.src], g.index[e.dst]] = e.weight
    assert m.tolist() == LAB_MATRIX
    assert g.position("A") == (0, 0) and g.position("B") == (1000, 0)
    assert g.position("D") == (0, 1000) and g.position("I") == (2000, 2000)
    assert g.edge("A", "B").weight == 2 and g.edge("B", "A").weight == 9
    assert g.edge("A", "B").length_mm == 1000 and g.edge("A", "E") is None


def test_layout_names():
    assert layout_names(2, 2) == list("ABCD")
    assert len(layout_names(5, 5)) == 25 and layout_names(5, 5)[-1] == "Y"
    names = layout_names(3, 10)
    assert names[0] == "r0c0" and names[12] == "r1c2" and names[-1] == "r2c9"
    g = Grid.from_layout(3, 10)
    assert g.position("r1c2") == (2000, 1000)


def test_default_weights_are_metres_both_ways():
    g = grid_from_data({"name": "u", "layout": {"rows": 2, "cols": 3, "spacing_mm": 500}})
    assert len(g.edges()) == 2 * (2 * 2 + 3)
    for e in g.edges():
        assert e.length_mm == 500 and e.weight == pytest.approx(0.5)
        assert g.edge(e.dst, e.src) is not None
    assert g.min_weight_per_mm() == pytest.approx(0.001)


def test_names_override():
    g = grid_from_data({"layout": {"rows": 1, "cols": 3}, "names": ["west", "mid", "east"]})
    assert g.position("east") == (2000, 0) and g.name == "grid"
    assert {(e.src, e.dst) for e in g.edges()} == {("west", "mid"), ("mid", "west"),
                                                    ("mid", "east"), ("east", "mid")}


def test_nodes_and_edges_form():
    g = grid_from_data({"name": "c", "nodes": {"A": [0, 0], "B": [1000, 0], "C": [1000, 1000]},
                        "edges": [["A", "B", 2], ["B", "A", 9],
                                  ["B", "C", 1.5, {"both": True, "length_mm": 1100}],
                                  {"from": "C", "to": "A", "weight": 4}]})
    assert g.edge("C", "B").weight == 1.5 and g.edge("C", "B").length_mm == 1100
    assert g.edge("C", "A").length_mm == pytest.approx(1000 * 2 ** 0.5)
    assert [(e.dst, e.weight) for e in g.out_edges("B")] == [("A", 9), ("C", 1.5)]


@pytest.mark.parametrize(("data", "key", "text"), [
    ([1, 2], "", "a grid must be a mapping"),
    ({"name": "x"}, "", "either `layout` or `nodes`"),
    ({"layout": {"rows": 2}}, "layout.cols", "missing required key"),
    ({"layout": {"rows": 2, "cols": 2, "spacing": 3}}, "layout.spacing", "unknown key"),
    ({"layout": {"rows": 2, "cols": 2, "spacing_mm": 0}}, "layout.spacing_mm", "greater than 0"),
    ({"layout": {"rows": 2, "cols": 2}, "weights": [[0, 1], [1, 0]]}, "weights", "2 rows"),
    ({"layout": {"rows": 1, "cols": 2}, "weights": [[0, 1], [1]]}, "weights[1]", "row has 1"),
    ({"layout": {"rows": 1, "cols": 2}, "weights": [[0, -1], [1, 0]]}, "weights[0][1]",
     "positive"),
    ({"layout": {"rows": 1, "cols": 2}, "weights": [[1, 1], [1, 0]]}, "weights[0][0]", "itself"),
    ({"layout": {"rows": 1, "cols": 2}, "weights": [[0, "x"], [1, 0]]}, "weights[0][1]",
     "expected a number"),
    ({"layout": {"rows": 1, "cols": 2}, "names": ["a", "a"]}, "names", "duplicate"),
    ({"nodes": {"A": [0, 0], "B": [1, 0]}, "edges": [["A", "B", 0]]}, "edges[0].weight",
     "positive"),
    ({"nodes": {"A": [0, 0], "B": [1, 0]}, "edges": [["A", "Q", 1]]}, "edges[0]", "'Q'"),
    ({"nodes": {"A": [0, 0], "B": [1, 0]}, "edges": [["A", "A", 1]]}, "edges[0]", "itself"),
    ({"nodes": {"A": [0, 0]}, "edges": [["A"]]}, "edges[0]", "expected [from, to, weight]"),
    ({"nodes": {"A": [0]}, "edges": []}, "nodes.A", "expected [x_mm, y_mm]"),
    ({"nodes": {"A": [0, 0], "B": [1, 0]}, "edges": [["A", "B", 1, {"bith": True}]]},
     "edges[0].bith", "unknown key"),
    ({"nodes": {"A": [0, 0], "B": [1, 0]}}, "edges", "expected a list"),
])
def test_bad_grids_name_the_key(data, key, text):
    with pytest.raises(ConfigError) as info:
        grid_from_data(data, "g.yaml")
    assert info.value.key == key and text in info.value.message
    assert str(info.value).startswith("g.yaml: ") and "\n" not in str(info.value)


def test_a_blocked_view_leaves_the_grid_alone():
    g = Grid.from_layout(2, 2)
    csr0 = g.csr().nnz
    v = g.with_blocked([("A", "B"), ("B", "A")])
    assert v is not g and v.base is g and g.blocked == [] and not g.is_blocked("A", "B")
    assert v.is_blocked("A", "B") and v.is_blocked("B", "A")
    assert v.blocked == [("A", "B"), ("B", "A")]
    assert v.csr().nnz == csr0 - 2 and v.csr(reverse=True).nnz == csr0 - 2
    assert g.csr().nnz == csr0
    assert int((~v.active_mask()).sum()) == 2
    assert [e.dst for e in v.out_edges("A")] == ["C"]
    assert all(j != v.index["B"] for j, _, _ in v.adjacency()[v.index["A"]])
    assert v.edge("A", "B") is not None  # blocked edges still exist
    one = v.with_blocked([])            # views add up; the same set gives the same view
    assert one is v and g.with_blocked([("B", "A"), ("A", "B")]) is v
    assert g.with_blocked([]) is g
    half = g.with_blocked([("B", "A")])
    assert not half.is_blocked("A", "B") and half.is_blocked("B", "A")
    assert half.csr().nnz == csr0 - 1
    assert g.with_blocked([("A", "D")]).blocked == []  # only edges that exist are listed


def test_layout_names_are_made_on_demand():
    g = Grid.from_layout(1000, 1000)
    assert len(g) == 1_000_000 and g.names[0] == "r0c0" and g.names[-1] == "r999c999"
    assert g.names[1001] == "r1c1" and g.index["r1c1"] == 1001
    assert "r999c999" in g and "r1000c0" not in g and "r01c1" not in g and "x" not in g
    assert g.position("r2c3") == (3000.0, 2000.0)
    small = Grid.from_layout(5, 6)
    assert list(small.names) == [f"r{r}c{c}" for r in range(5) for c in range(6)]
    assert small.names[2:4] == ["r0c2", "r0c3"]


def test_reverse_csr_is_the_transpose():
    g = grid_from_data({"nodes": {"A": [0, 0], "B": [1, 0], "C": [2, 0]},
                        "edges": [["A", "B", 2], ["B", "C", 3], ["C", "B", 4]]})
    assert (g.csr(reverse=True).toarray() == g.csr().toarray().T).all()
    assert g.csr().toarray()[0, 1] == 2


def test_block_unknown_node_is_input_error():
    g = Grid.from_layout(2, 2)
    with pytest.raises(InputError, match="'Z' is not a node"):
        g.with_blocked([("A", "Z")])


def test_missing_and_broken_files(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_grid(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("layout: {rows: 2\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="YAML syntax error at line"):
        load_grid(bad)
