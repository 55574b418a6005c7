"""Route -> motions: the original program's examples, U-turns, final headings, per-motion
detail, errors."""

import pytest

from gridbt.errors import InputError, PlanningError
from gridbt.world.grid import Grid
from gridbt.world.gridfile import grid_from_data
from gridbt.world.motions import Motion, compass_index, edge_compass, route_motions

N, E, S, W = 90.0, 0.0, 270.0, 180.0


@pytest.fixture()
def lab():
    return Grid.from_layout(3, 3, name="lab")


def test_a_to_b_facing_north_begins_right_then_straight(lab):
    assert route_motions(lab, ["A", "B"], N).motions == ["R", "S"]


def test_at_b_heading_east_going_to_e_turns_left(lab):
    assert route_motions(lab, ["B", "E"], E).motions == ["L", "S"]
    assert route_motions(lab, ["A", "B", "E"], N).motions == ["R", "S", "L", "S"]


def test_dijkstra_lab_route(lab):
    assert route_motions(lab, list("ADGHI"), N).motions == list("SSRSS")
    assert route_motions(lab, list("ADGHI"), N, S).motions == list("SSRSSR")


def test_u_turn_and_headings(lab):
    m = route_motions(lab, ["B", "A"], E)
    assert m.motions == ["U", "S"] and m.headings == [W, W]
    m = route_motions(lab, list("ABE"), N, W)
    assert m.headings == [E, E, N, N, W]
    assert m.turn_quarters() == 3


def test_motion_detail_names_nodes_and_edges(lab):
    m = route_motions(lab, list("ADGH"), N, S)
    assert m.items == [
        Motion("S", "A", ("A", "D"), N, N),
        Motion("S", "D", ("D", "G"), N, N),
        Motion("R", "G", None, N, E),
        Motion("S", "G", ("G", "H"), E, E),
        Motion("R", "H", None, E, S),
    ]


def test_empty_route_only_turns_to_goal_heading(lab):
    assert route_motions(lab, [], N).motions == []
    m = route_motions(lab, [], N, S, at="E")
    assert m.motions == ["U"] and m.items[0].node == "E"
    assert route_motions(lab, ["E"], N, E).items == [Motion("R", "E", None, N, E)]


def test_headings_in_degrees_and_hand_laid_grids():
    g = grid_from_data({"name": "taped", "nodes": {"A": [0, 0], "B": [1020, 40],
                                                   "C": [1000, 1030]},
                        "edges": [["A", "B", 1, {"both": True}], ["B", "C", 1]]})
    assert route_motions(g, list("ABC"), 92.0, 180).motions == ["R", "S", "L", "S", "L"]
    assert compass_index(-90) == 3 and compass_index(450) == 1


def test_diagonal_edge_is_a_clear_error():
    g = grid_from_data({"name": "diag", "nodes": {"A": [0, 0], "B": [1000, 1000]},
                        "edges": [["A", "B", 1]]})
    with pytest.raises(InputError, match=r"edge A→B runs at 45°.*diagonal"):
        route_motions(g, ["A", "B"], N)
    assert edge_compass(g).tolist() == [-1]


def test_heading_between_compass_directions_is_an_error(lab):
    with pytest.raises(InputError, match="start heading 45°"):
        route_motions(lab, ["A", "B"], 45.0)
    with pytest.raises(InputError, match="goal heading 30°"):
        route_motions(lab, ["A", "B"], N, 30.0)


def test_route_must_follow_edges(lab):
    with pytest.raises(PlanningError, match="no edge A→E"):
        route_motions(lab, ["A", "E"], N)
    with pytest.raises(InputError, match="'Q' is not a node"):
        route_motions(lab, ["A", "Q"], N)


def test_edge_compass_of_a_layout(lab):
    k = edge_compass(lab)
    assert set(k.tolist()) == {0, 1, 2, 3}
    for e, kk in enumerate(k.tolist()):
        (xa, ya), (xb, yb) = lab.xy[lab.src[e]], lab.xy[lab.dst[e]]
        assert {0: xb > xa, 1: yb > ya, 2: xb < xa, 3: yb < ya}[kk]
