"""Planner benchmark: gridbt against networkx and scipy.sparse.csgraph, measured in one run.

Square grids of 100×100 and 1000×1000 nodes, every neighbour edge both ways, random
positive weights (uniform 1..10, fixed seed), corner to corner. Prints one table with
times and ratios (peer time / gridbt time, so > 1 means gridbt is faster) and checks that
every planner's cost equals the peers'. Then `gridbt plan` on a 1000×1000 layout mission
end to end (a new process: start, imports, mission and grid load, plan, ties, motions,
JSON out) beside networkx building the same graph and running Dijkstra on it.
Run: `.venv/bin/python bench/planners.py [--quick]`.

Targets: 1000×1000 dijkstra ≤ 1.0 s and ≥ 5× networkx; 100×100 re-plan ≤ 10 ms; astar ≥ 2×
networkx astar_path; `gridbt plan` on 1000×1000 end to end ≤ 1.0 s.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import networkx as nx
import numpy as np
from scipy.sparse.csgraph import dijkstra as sp_dijkstra

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gridbt.control.config import ControlConfig  # noqa: E402
from gridbt.planning.fastest import _state_graph  # noqa: E402
from gridbt.planning.graph import _heuristic  # noqa: E402
from gridbt.planning.registry import plan_from  # noqa: E402
from gridbt.world.grid import Grid  # noqa: E402

SEED = 20240611
CONTROL = ControlConfig(speed_mm_s=200.0, turn_speed_deg_s=90.0)


def make_grid(n: int, seed: int = SEED) -> Grid:
    """An n×n lattice with uniform(1, 10) weights on every directed neighbour edge."""
    grid = Grid.from_layout(n, n, name=f"bench{n}")
    grid.weight = np.random.default_rng(seed).uniform(1.0, 10.0, len(grid.src))
    return grid


def to_nx(grid: Grid) -> nx.DiGraph:
    """The same graph for networkx, nodes by index."""
    g = nx.DiGraph()
    g.add_nodes_from(range(len(grid)))
    g.add_weighted_edges_from(zip(grid.src.tolist(), grid.dst.tolist(), grid.weight.tolist(),
                                  strict=True))
    return g


def timed(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    """Median wall time of `repeat` calls and the last result."""
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def same(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-9)


def bench_size(n: int, rows: list[tuple], targets: list[tuple], quick: bool) -> None:
    """Time every planner task on an n×n grid and append table rows."""
    big = n >= 1000
    reps, peer_reps = (1, 1) if big else (5, 3)
    s, t = 0, n * n - 1
    start, goal = "r0c0", f"r{n - 1}c{n - 1}"

    grid = make_grid(n)
    cold, res = timed(lambda: plan_from(grid, "dijkstra", start, 90.0, goal), 1)
    warm, res = timed(lambda: plan_from(grid, "dijkstra", start, 90.0, goal), reps)
    warm_nt, _ = timed(lambda: plan_from(grid, "dijkstra", start, 90.0, goal, ties=False), reps)
    csr = grid.csr()
    sp_t, sp_d = timed(lambda: sp_dijkstra(csr, indices=s), peer_reps)
    assert same(float(sp_d[t]), res.cost)
    g = None
    nx_t = nx_a = math.nan
    if not quick or not big:
        g = to_nx(grid)
        nx_t, (nx_d, _) = timed(lambda: nx.single_source_dijkstra(g, s, t), peer_reps)
        assert same(nx_d, res.cost)
    if big:
        targets.append(("1000×1000 dijkstra ≤ 1.0 s (first call)", cold <= 1.0))
        targets.append(("1000×1000 dijkstra ≥ 5× networkx (first call)", nx_t / cold >= 5.0
                        if g is not None else None))
    rows.append((n, "dijkstra (first call: CSR + ties)", cold, nx_t, sp_t))
    rows.append((n, "dijkstra (warm, with ties)", warm, nx_t, sp_t))
    rows.append((n, "dijkstra (warm, no ties)", warm_nt, nx_t, sp_t))

    fresh = make_grid(n)
    a_cold, a_res = timed(lambda: plan_from(fresh, "astar", start, 90.0, goal), 1)
    a_warm, a_res = timed(lambda: plan_from(grid, "astar", start, 90.0, goal), reps)
    assert same(a_res.cost, res.cost)
    if g is not None:
        h = _heuristic(grid, t)
        nx_a, path = timed(lambda: nx.astar_path(g, s, t, heuristic=lambda u, v: h[u]),
                           peer_reps)
        assert same(nx.path_weight(g, path, "weight"), res.cost)
    rows.append((n, f"astar (first call, {a_res.expanded} expanded)", a_cold, nx_a, sp_t))
    rows.append((n, "astar (warm, with ties)", a_warm, nx_a, sp_t))
    targets.append((f"{n}×{n} astar ≥ 2× networkx astar_path", nx_a / a_warm >= 2.0
                    if g is not None else None))

    # weights 1..1.2 per metre, west to east along the middle row: an informative heuristic
    tight = make_grid(n, SEED + 2)
    mid = n // 2
    west, east, ws, et = f"r{mid}c0", f"r{mid}c{n - 1}", mid * n, mid * n + n - 1
    tight.weight = np.random.default_rng(SEED + 2).uniform(1.0, 1.2, len(tight.src))
    plan_from(tight, "astar", west, 90.0, east)
    t_warm, t_res = timed(lambda: plan_from(tight, "astar", west, 90.0, east), reps)
    tcsr = tight.csr()
    sp_tt, sp_td = timed(lambda: sp_dijkstra(tcsr, indices=ws), peer_reps)
    assert same(float(sp_td[et]), t_res.cost)
    nx_tt = math.nan
    if g is not None:
        del g
        gt = to_nx(tight)
        ht = _heuristic(tight, et)
        nx_tt, path = timed(lambda: nx.astar_path(gt, ws, et, heuristic=lambda u, v: ht[u]),
                            peer_reps)
        assert same(nx.path_weight(gt, path, "weight"), t_res.cost)
        del gt
    rows.append((n, f"astar W→E, weights 1..1.2 ({t_res.expanded} exp.)", t_warm, nx_tt, sp_tt))

    f_cold, f_res = timed(lambda: plan_from(grid, "fastest", start, 90.0, goal, None, CONTROL),
                          1)
    rows.append((n, "fastest (first call: builds the state graph)", f_cold, math.nan, math.nan))
    f_warm, f_res = timed(lambda: plan_from(grid, "fastest", start, 90.0, goal, None, CONTROL),
                          reps)
    fwd = _state_graph(grid, CONTROL)[0]
    sp_f, sp_fd = timed(lambda: sp_dijkstra(fwd, indices=s * 4 + 1), peer_reps)
    assert same(float(min(sp_fd[t * 4:t * 4 + 4])), f_res.cost)
    nx_f = math.nan
    if not big:
        sg = nx.DiGraph()
        coo = fwd.tocoo()
        sg.add_weighted_edges_from(zip(coo.row.tolist(), coo.col.tolist(), coo.data.tolist(),
                                       strict=True))
        nx_f, dd = timed(lambda: nx.single_source_dijkstra_path_length(sg, s * 4 + 1),
                         peer_reps)
        assert same(min(dd[t * 4 + k] for k in range(4)), f_res.cost)
    rows.append((n, "fastest (warm; peers on the state graph)", f_warm, nx_f, sp_f))

    if not big:
        for planner in ("dijkstra", "astar", "fastest"):
            replans = replan_times(n, planner)
            rows.append((n, f"{planner} re-plan after a block (median of {len(replans)})",
                         statistics.median(replans), math.nan, math.nan))
            rows.append((n, f"{planner} re-plan after a block (worst)", max(replans),
                         math.nan, math.nan))
            if planner == "dijkstra":
                targets.append((f"{n}×{n} re-plan ≤ 10 ms (worst of {len(replans)})",
                                max(replans) <= 0.010))


def replan_times(n: int, planner: str, count: int = 20) -> list[float]:
    """Drive along the route; every few nodes block the next edge and re-plan from there."""
    grid = make_grid(n, SEED + 1)
    goal = f"r{n - 1}c{n - 1}"
    route = plan_from(grid, planner, "r0c0", 90.0, goal, None, CONTROL).route
    times, here = [], 0
    blocked: set[tuple[str, str]] = set()
    for _ in range(count):
        here = min(here + 5, len(route) - 2)
        a, b = route[here], route[here + 1]
        blocked |= {(a, b), (b, a)}
        t0 = time.perf_counter()
        res = plan_from(grid, planner, a, 90.0, goal, None, CONTROL, blocked=blocked)
        times.append(time.perf_counter() - t0)
        assert res.ok and (a, b) not in zip(res.route, res.route[1:], strict=False)
        route, here = res.route, 0
    return times


def bench_cli(n: int, rows: list[tuple], targets: list[tuple], repeat: int = 3) -> None:
    """`gridbt plan` on an n×n layout mission, end to end in a new process, against
    networkx building the same graph and running Dijkstra on it."""
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, f"layout{n}.yaml")
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(f"name: layout {n}x{n}\n"
                     f"grid: {{name: layout{n}, layout: {{rows: {n}, cols: {n}}}}}\n"
                     f"start: {{node: r0c0, heading: N}}\n"
                     f"goal: {{node: r{n - 1}c{n - 1}}}\nplanner: dijkstra\n")
        cmd = [sys.executable, "-m", "gridbt", "plan", path, "--json"]
        times, out = [], {}
        for _ in range(repeat):
            t0 = time.perf_counter()
            p = subprocess.run(cmd, capture_output=True, text=True, check=True)
            times.append(time.perf_counter() - t0)
            out = json.loads(p.stdout)
    ours = statistics.median(times)

    def networkx_plan() -> float:
        grid = Grid.from_layout(n, n)
        g = to_nx(grid)
        return nx.single_source_dijkstra(g, 0, n * n - 1)[0]

    nx_t, nx_cost = timed(networkx_plan, 1)
    assert same(nx_cost, out["cost"]) and len(out["route"]) == 2 * n - 1
    rows.append((n, f"`gridbt plan` end to end (median of {repeat})", ours, nx_t, math.nan))
    targets.append((f"`gridbt plan` {n}×{n} end to end ≤ 1.0 s (median {ours:.2f} s, best "
                    f"{min(times):.2f} s)", ours <= 1.0))


def fmt(x: float) -> str:
    if math.isnan(x):
        return "—"
    return f"{x * 1000:9.1f} ms" if x < 1 else f"{x:9.2f} s "


def ratio(peer: float, ours: float) -> str:
    return "—" if math.isnan(peer) else f"{peer / ours:7.1f}×"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip networkx on 1000×1000")
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 1000])
    args = ap.parse_args(argv)
    rows: list[tuple] = []
    targets: list[tuple] = []
    for n in args.sizes:
        bench_size(n, rows, targets, args.quick)
    if 1000 in args.sizes:
        bench_cli(1000, rows, targets)
    print(f"seed {SEED}, weights uniform(1, 10), corner to corner; ratio = peer time / gridbt")
    head = f"{'grid':>9}  {'task':<44} {'gridbt':>12} {'networkx':>12} {'scipy':>12} " \
           f"{'nx ratio':>9} {'scipy ratio':>11}"
    print(head)
    print("-" * len(head))
    for n, task, ours, nxt, spt in rows:
        print(f"{n:>4}×{n:<4}  {task:<44} {fmt(ours):>12} {fmt(nxt):>12} {fmt(spt):>12} "
              f"{ratio(nxt, ours):>9} {ratio(spt, ours):>11}")
    print("networkx and scipy times exclude building their graphs (except on the `gridbt plan`"
          " row, where networkx builds the graph too); gridbt's first calls include its"
          " CSR/state-graph build;\nwarm astar reuses the reduced-cost graph of the same goal"
          " (as a re-plan without a new block would).")
    for text, ok in targets:
        print(f"target {text}: {'—' if ok is None else 'met' if ok else 'MISSED'}")
    return 0 if all(ok is not False for _, ok in targets) else 1


if __name__ == "__main__":
    sys.exit(main())
