"""Planners on the lab mission (the original's weights and routes), blocked edges,
start == goal, failures."""

import pytest

from gridbt.control.config import ControlConfig
from gridbt.errors import ConfigError, InputError
from gridbt.mission.legs import plan_route
from gridbt.mission.loading import load_mission
from gridbt.planning.graph import MAX_TIES, PlanResult
from gridbt.planning.registry import PLANNERS, plan_from, planner_named
from gridbt.world.grid import Grid
from gridbt.world.gridfile import grid_from_data
from gridbt.world.motions import route_motions
from tests.conftest import LAB

OPTIMAL = ("dijkstra", "bfs", "dfs", "astar")


def two_way(*edges):
    return {e for a, b in edges for e in ((a, b), (b, a))}


def plan(mission, name=None, blocked=()) -> PlanResult:
    """The mission's route from its start with planner `name` and `blocked` edges."""
    return plan_route(mission, mission.start.node, mission.start.heading, blocked,
                      planner=name).result


def test_greedy_lab_route(lab):
    r = plan(lab, "greedy")
    assert r.ok and r.route == list("ABEFI") and r.cost == 10
    assert r.ties == []


def test_dijkstra_lab_route(lab):
    r = plan(lab, "dijkstra")
    assert r.ok and r.route == list("ADGHI") and r.cost == 7
    assert r.ties == []


@pytest.mark.parametrize("name", OPTIMAL)
def test_optimal_planners_cost_7(lab, name):
    r = plan(lab, name)
    assert r.ok and r.cost == 7 and r.route == list("ADGHI") and r.expanded > 0


def test_mission_planner_is_the_default(lab):
    assert plan(lab).planner == "dijkstra"


def test_dijkstra_motions_from_a_facing_north(lab):
    r = plan(lab, "dijkstra")
    assert route_motions(lab.grid, r.route, lab.start.heading).motions == list("SSRSS")
    south = load_mission(LAB, ["goal.heading=S"])
    assert route_motions(south.grid, r.route, south.start.heading,
                         south.goal.heading).motions == list("SSRSSR")


def test_blocked_edge_changes_every_optimal_route(lab):
    for name in OPTIMAL:
        r = plan(lab, name, two_way(("D", "G")))
        assert r.ok, name
        assert ("D", "G") not in zip(r.route, r.route[1:], strict=False)
        assert r.cost == 9, name  # A B C F I: 2 + 5 + 1 + 1 and A D E F I: 3 + 2 + 3 + 1
        assert sorted([r.route] + r.ties) == [list("ABCFI"), list("ADEFI")], name


def test_blocked_edges_honoured_by_greedy(lab):
    r = plan(lab, "greedy", two_way(("B", "E")))
    assert r.ok and r.route == list("ABCFI") and r.cost == 9


@pytest.mark.parametrize("name", list(PLANNERS))
def test_unreachable_is_a_failure_with_reason(lab, name):
    r = plan(lab, name, two_way(("A", "B"), ("A", "D")))
    assert not r.ok and r.route == [] and r.reason
    assert "A" in r.reason


@pytest.mark.parametrize("name", list(PLANNERS))
def test_start_equals_goal_is_empty_success(lab, name):
    r = plan_from(lab.grid, name, "E", 90.0, "E")
    assert r.ok and r.route == [] and r.cost == 0 and r.ties == []


def test_start_equals_goal_with_final_turn():
    g = Grid.from_layout(2, 2)
    r = plan_from(g, "fastest", "A", 90.0, "A", 0.0, ControlConfig(turn_speed_deg_s=45))
    assert r.ok and r.route == [] and r.cost == 2.0
    assert route_motions(g, [], 90.0, 0.0, at="A").motions == ["R"]


def test_greedy_dead_end():
    g = grid_from_data({"name": "t", "nodes": {"A": [0, 0], "B": [1000, 0], "C": [0, 1000]},
                        "edges": [["A", "B", 1], ["A", "C", 2], ["C", "A", 1]]})
    r = plan_from(g, "greedy", "A", 0.0, "C")
    assert not r.ok and "dead end at B" in r.reason
    assert plan_from(g, "dijkstra", "A", 0.0, "C").route == ["A", "C"]


def test_replan_from_current_node_and_heading(lab):
    r = plan_from(lab.grid, "dijkstra", "D", 90.0, "I", blocked=two_way(("G", "H")))
    assert r.ok and r.route[0] == "D" and r.route[-1] == "I"
    assert r.route == list("DEFI") and r.cost == 2 + 3 + 1


def test_ties_listed_in_a_fixed_order():
    g = Grid.from_layout(3, 3)
    r = plan_from(g, "dijkstra", "A", 90.0, "I")
    assert r.cost == pytest.approx(4.0)
    every = sorted([r.route] + r.ties)
    assert len(every) == 6 and len(r.ties) == 5
    assert r.ties == sorted(r.ties)
    assert every == [list(x) for x in ("ABCFI", "ABEFI", "ABEHI", "ADEFI", "ADEHI", "ADGHI")]


def test_ties_are_capped():
    g = Grid.from_layout(6, 6)  # C(10, 5) = 252 monotone routes corner to corner
    r = plan_from(g, "astar", "r0c0", 90.0, "r5c5")
    assert len(r.ties) == MAX_TIES and r.ties_truncated
    assert len({tuple(t) for t in r.ties}) == MAX_TIES


def test_fastest_counts_turns():
    g = Grid.from_layout(3, 3)
    ctl = ControlConfig(speed_mm_s=200, turn_speed_deg_s=90)
    r = plan_from(g, "fastest", "A", 90.0, "I", None, ctl)
    assert r.route == list("ADGHI") and r.cost == pytest.approx(4000 / 200 + 1)
    r = plan_from(g, "fastest", "A", 0.0, "I", 90.0, ctl)
    assert r.route == list("ABCFI") and r.cost == pytest.approx(21)
    r = plan_from(g, "fastest", "A", 270.0, "B", None, ctl)  # facing south: one left turn
    assert r.route == ["A", "B"] and r.cost == pytest.approx(5 + 1)


def test_fastest_prefers_fewer_turns_over_lab_weights(lab):
    r = plan(lab, "fastest")
    # the time at the mission's speeds: four 1 m edges at 600 mm/s and one 90° turn at 180°/s
    assert r.route == list("ADGHI") and r.cost == pytest.approx(4 * 1000 / 600 + 90 / 180)
    assert route_motions(lab.grid, r.route, 90.0).turn_quarters() == 1


def test_unknown_planner_and_node_are_input_errors(lab):
    with pytest.raises(ConfigError, match="--planner: 'quickest' is not a planner"):
        planner_named("quickest", "--planner")
    with pytest.raises(ConfigError, match="planner: 'quickest' is not a planner"):
        load_mission(LAB, ["planner=quickest"])
    with pytest.raises(ConfigError, match="'quickest' is not a planner"):
        plan_from(lab.grid, "quickest", "A", 90.0, "I")
    with pytest.raises(InputError, match="'Z' is not a node"):
        plan_from(lab.grid, "dijkstra", "Z", 90.0, "I")


def test_fastest_rejects_diagonal_edges():
    g = grid_from_data({"name": "diag", "nodes": {"A": [0, 0], "B": [1000, 1000]},
                        "edges": [["A", "B", 1]]})
    with pytest.raises(InputError, match="diagonal"):
        plan_from(g, "fastest", "A", 90.0, "B")


def test_dfs_gives_up_on_huge_searches(monkeypatch):
    import gridbt.planning.searches as planning

    monkeypatch.setattr(planning, "DFS_MAX_EXPANSIONS", 50)
    r = plan_from(Grid.from_layout(8, 8), "dfs", "r0c0", 90.0, "r7c7")
    assert not r.ok and "gave up after 50 expansions" in r.reason


@pytest.mark.parametrize("name", ["fastest", "astar", "dijkstra"])
def test_replans_with_blocked_edges_match_a_fresh_grid_and_leave_the_grid_alone(name):
    g = Grid.from_layout(4, 4)
    ctl = ControlConfig()
    first = plan_from(g, name, "A", 90.0, "P", None, ctl)
    blocked: set[tuple[str, str]] = set()
    for a, b in zip(first.route[:-1], first.route[1:], strict=True):
        blocked |= two_way((a, b))
        again = plan_from(g, name, "A", 90.0, "P", None, ctl, blocked=blocked)
        ref = plan_from(Grid.from_layout(4, 4), name, "A", 90.0, "P", None, ctl,
                        blocked=sorted(blocked))
        assert (again.route, again.cost, again.ties) == (ref.route, ref.cost, ref.ties)
        assert (a, b) not in zip(again.route, again.route[1:], strict=False)
        assert g.blocked == []
        blocked -= two_way((a, b))
    back = plan_from(g, name, "A", 90.0, "P", None, ctl)
    assert (back.route, back.cost, back.ties) == (first.route, first.cost, first.ties)


def test_one_registry_of_planners_with_one_check():
    assert set(PLANNERS) == {"greedy", "dijkstra", "bfs", "dfs", "astar", "fastest"}
    assert all(planner_named(n) is PLANNERS[n] for n in PLANNERS)
    with pytest.raises(InputError, match=r"'nope' is not a planner \(planners: greedy, "):
        planner_named("nope")
