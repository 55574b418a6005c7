"""Tracking benchmark: closed-loop runs on the simulator at 20 mm/s (the original) up to 400.

Two scenarios, each with latency compensation on and off, default camera latency
(230 ± 20 ms, 3 % spikes to ~480 ms):

- edge:  one 1000 mm edge (A→D of the lab grid);
- route: the lab mission A→I (Dijkstra: A D G H I, motions S S R S S from A facing N).

Every camera frame goes through `detect_line`; the controllers are gridbt.control's; the
figures come from the simulator's ground truth: cross-track RMS and max (mm, over every
tick on every edge), stop error at the end node (mm along the edge, + = past it), turn
heading error (deg), completion time (virtual s) and the ratio of the original's
completion time at 20 mm/s to this run's (> 1 = faster than the original). Several seeds
per cell, averaged (max over seeds for the max columns). The last lines give the minimum
stable pure-pursuit lookahead (Ollero & Heredia with delay) per speed.

Run: `.venv/bin/python bench/tracking.py [--quick] [--seeds N] [--json]`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gridbt.control import effective_delay_s, min_stable_lookahead  # noqa: E402
from gridbt.hw.sim import SimDriver, make_sim  # noqa: E402
from gridbt.mission import load_mission  # noqa: E402
from gridbt.motions import route_motions  # noqa: E402
from gridbt.planning import plan  # noqa: E402

MISSION = ROOT / "missions" / "lab_a_to_i.yaml"
SPEEDS = (20.0, 50.0, 100.0, 200.0, 300.0, 400.0)
QUICK_SPEEDS = (20.0, 100.0, 300.0, 400.0)


def run_once(scenario: str, speed: float, compensate: bool, seed: int) -> dict:
    """One closed-loop run; metrics from ground truth."""
    mission = load_mission(MISSION, [f"sim.seed={seed}"])
    cfg = dataclasses.replace(mission.control, speed_mm_s=speed,
                              latency_compensation=compensate)
    sim = make_sim(mission)
    drv = SimDriver(sim, cfg)
    wall = time.perf_counter()
    if scenario == "edge":
        legs = [drv.follow_edge("A", "D")]
    else:
        route = plan(mission, "dijkstra").route
        items = route_motions(mission.grid, route, mission.start.heading,
                              mission.goal.heading).items
        legs = drv.run_motions(items)
    wall = time.perf_counter() - wall
    edges = [leg for leg in legs if leg.kind == "edge"]
    turns = [leg for leg in legs if leg.kind == "turn"]
    ct = np.concatenate([np.asarray(leg.cross_track_mm) for leg in edges])
    virtual = sim.clock.now()
    return {
        "ok": all(leg.ok for leg in legs) and len(legs) >= (1 if scenario == "edge" else 5),
        "rms": float(np.sqrt(np.mean(ct * ct))),
        "max": float(np.max(np.abs(ct))),
        "stop": max((leg.stop_error_mm for leg in edges), key=abs),
        "turn": max((abs(leg.heading_error_deg) for leg in turns), default=float("nan")),
        "time": legs[-1].t_end - legs[0].t_start,
        "wall": wall,
        "virtual": virtual,
    }


def cell(scenario: str, speed: float, compensate: bool, seeds: int) -> dict:
    """Runs over seeds 1..n: means, and max over seeds for the max columns."""
    runs = [run_once(scenario, speed, compensate, s) for s in range(1, seeds + 1)]
    return {
        "scenario": scenario, "speed_mm_s": speed, "compensation": compensate,
        "ok": sum(r["ok"] for r in runs), "runs": len(runs),
        "rms_mm": float(np.mean([r["rms"] for r in runs])),
        "max_mm": float(np.max([r["max"] for r in runs])),
        "stop_mm_mean_abs": float(np.mean([abs(r["stop"]) for r in runs])),
        "stop_mm_worst": float(max((r["stop"] for r in runs), key=abs)),
        "turn_err_deg_max": float(np.max([r["turn"] for r in runs])),
        "time_s": float(np.mean([r["time"] for r in runs])),
        "wall_s": float(np.sum([r["wall"] for r in runs])),
        "virtual_s": float(np.sum([r["virtual"] for r in runs])),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer speeds, one seed")
    ap.add_argument("--seeds", type=int, default=None, help="seeds per cell (default 3)")
    ap.add_argument("--json", action="store_true", help="print the rows as one JSON object")
    args = ap.parse_args(argv)
    speeds = QUICK_SPEEDS if args.quick else SPEEDS
    seeds = args.seeds or (1 if args.quick else 3)
    rows = []
    t0 = time.perf_counter()
    for scenario in ("edge", "route"):
        for comp in (True, False):
            for v in speeds:
                rows.append(cell(scenario, v, comp, seeds))
    base = {(r["scenario"], r["compensation"]): r["time_s"] for r in rows
            if r["speed_mm_s"] == 20.0}
    for r in rows:
        ref = base.get((r["scenario"], r["compensation"]))
        r["ratio_vs_20"] = ref / r["time_s"] if ref else None
    mission = load_mission(MISSION)
    lag = mission.sim.body.tau_s
    latency = mission.sim.camera.latency_ms / 1000.0
    tick = 0.05
    stab = []
    for v in speeds:
        on = dataclasses.replace(mission.control, latency_compensation=True)
        off = dataclasses.replace(mission.control, latency_compensation=False)
        stab.append({
            "speed_mm_s": v,
            "min_L_compensated_mm": min_stable_lookahead(v, lag, effective_delay_s(on, latency,
                                                                                   tick)),
            "min_L_uncompensated_mm": min_stable_lookahead(
                v, lag, effective_delay_s(off, latency, tick) + latency / 2.0),
            "lookahead_mm": mission.control.lookahead_mm,
        })
    total = time.perf_counter() - t0
    if args.json:
        print(json.dumps({"rows": rows, "stability": stab, "seeds": seeds,
                          "bench_wall_s": total}))
        return 0
    print(f"tracking bench: lab grid, default latency {latency * 1000:.0f} ms, velocity lag "
          f"{lag * 1000:.0f} ms, tick {tick * 1000:.0f} ms, {seeds} seed(s) per row")
    head = (f"{'scenario':8} {'comp':4} {'v mm/s':>6} {'ok':>4} {'rms mm':>7} {'max mm':>7} "
            f"{'|stop| mm':>9} {'worst':>7} {'turn°':>6} {'time s':>7} {'×20mm/s':>8} "
            f"{'sim×':>6}")
    print(head)
    print("-" * len(head))
    for r in rows:
        turn = "" if np.isnan(r["turn_err_deg_max"]) else f"{r['turn_err_deg_max']:.2f}"
        print(f"{r['scenario']:8} {'on' if r['compensation'] else 'off':4} "
              f"{r['speed_mm_s']:6.0f} {r['ok']:>2}/{r['runs']} {r['rms_mm']:7.2f} "
              f"{r['max_mm']:7.2f} {r['stop_mm_mean_abs']:9.1f} {r['stop_mm_worst']:7.1f} "
              f"{turn:>6} {r['time_s']:7.2f} {r['ratio_vs_20']:8.2f} "
              f"{r['virtual_s'] / max(r['wall_s'], 1e-9):6.0f}")
    print()
    print("minimum stable lookahead (mm), velocity lag "
          f"{lag * 1000:.0f} ms; without compensation the delay is latency + tick/2 + half a "
          "frame period (zero-order hold):")
    for s in stab:
        print(f"  {s['speed_mm_s']:5.0f} mm/s: compensated {s['min_L_compensated_mm']:6.1f}  "
              f"uncompensated {s['min_L_uncompensated_mm']:6.1f}  (configured "
              f"{s['lookahead_mm']:.0f})")
    print(f"\nbench wall time {total:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
