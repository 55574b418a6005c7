"""Tracking benchmark: the mission tree on the simulator, scored against ground truth.

Two tables, both runs of the real executive (`gridbt.app.runner.run_mission`): the tree's
skills do the per-frame work (every camera frame through `detect_line`, the controllers
of gridbt.control.line_follower); a `gridbt.executive.scoring.LegScorer` observer scores every
edge and turn.

Missions (the default): the lab mission at the defaults and on `lab_bad_day.yaml`, the
10x10 floor corner to corner (`planner: fastest`, at 600 mm/s), 200 mm tape gaps on every
edge of the lab route, half the light, a 4x4 grid of 300 mm edges and 2 s of camera
latency, several seeds each. Columns: runs that succeeded, simulated time (mean and
worst), cross-track RMS and max (mm, over every tick of every edge), the final error
(mm, the robot at rest to the true goal node: mean and worst), turn times (s, worst),
SUCCESS runs more than 50 mm off their goal, and the same figures of the code before the
motion work (`bench/baseline_honest_done.json`, recorded with `--record` from commit
a0e466c, the simulator work before the motion work: `GRIDBT_CODE=/path/to/that/checkout
python bench/tracking.py --record FILE`) with the ratio of the times.

Speeds (`--speeds`): one edge and the lab route at 20 mm/s (the original) up to 400, latency
compensation on and off: cross-track RMS and max, stop error at the end node (mm along the
edge, + = past it), turn heading error (deg), completion time, the final error and the
ratio of the run at 20 mm/s to this one (> 1 = faster than the original), then the
minimum stable pure-pursuit lookahead (Ollero & Heredia with delay) per speed.

Scenarios and columns are tables (`MISSIONS`, `SCENARIOS`, `COLUMNS`): a new scenario is
one entry (a mission file and `--set` overrides), a new figure one column.

Run: `.venv/bin/python bench/tracking.py [--seeds N] [--mission NAME]... [--json]`,
`... --speeds [--quick] [--scenario NAME]... [--speed MM_S]...`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: the gridbt code to measure (default: this checkout); the missions are this checkout's
CODE = Path(os.environ.get("GRIDBT_CODE", str(ROOT))).resolve()
sys.path.insert(0, str(CODE))

from gridbt.app.runner import RunOptions, run_mission  # noqa: E402
from gridbt.control.line_follower import effective_delay_s, min_stable_lookahead  # noqa: E402
from gridbt.executive.scoring import LegScorer, ScoredMotion  # noqa: E402
from gridbt.mission.loading import Mission, load_mission  # noqa: E402

LAB = ROOT / "missions" / "lab_a_to_i.yaml"
BAD_DAY = ROOT / "missions" / "lab_bad_day.yaml"
SPEEDS = (20.0, 50.0, 100.0, 200.0, 300.0, 400.0)
QUICK_SPEEDS = (20.0, 100.0, 300.0, 400.0)


@dataclass(frozen=True)
class Scenario:
    """A mission to run: a file, `--set` overrides, and how many legs a complete run has."""

    mission: Path
    overrides: tuple[str, ...] = ()
    legs: int = 1
    about: str = ""


#: The scenarios by name, in table order.
SCENARIOS: dict[str, Scenario] = {
    "edge": Scenario(LAB, ("goal.node=D",), 1, "one 1000 mm edge, A→D of the lab grid"),
    "route": Scenario(LAB, (), 5, "the lab mission A→I (dijkstra: A D G H I, S S R S S)"),
    "badday": Scenario(BAD_DAY, (), 5, "the lab mission on lab_bad_day.yaml (everything "
                       "turned up)"),
}


GAPS = "sim.faults.tape_gaps=[" + ", ".join(
    f"{{edge: [{a}, {b}], from_mm: 400, to_mm: 600}}" for a, b in ("AD", "DG", "GH", "HI")) + "]"


@dataclass(frozen=True)
class MissionCase:
    """A row of the missions table: a mission file, `--set` overrides, seeds."""

    mission: str
    overrides: tuple[str, ...] = ()
    seeds: int = 5
    about: str = ""


#: The missions table, in order (mission files relative to the repository).
MISSIONS: dict[str, MissionCase] = {
    "lab": MissionCase("missions/lab_a_to_i.yaml", (), 10, "lab A→I at the defaults"),
    "badday": MissionCase("missions/lab_bad_day.yaml", (), 10, "lab A→I on lab_bad_day.yaml"),
    "floor10": MissionCase("missions/floor10x10.yaml", ("control.speed_mm_s=600",), 2,
                           "10x10 floor corner to corner, fastest, both at 600 mm/s"),
    "gaps": MissionCase("missions/lab_a_to_i.yaml", (GAPS,), 5,
                        "lab A→I, a 200 mm gap on every edge (400-600 mm along)"),
    "gaps400": MissionCase("missions/lab_a_to_i.yaml", (GAPS, "control.speed_mm_s=400"), 5,
                           "the same at 400 mm/s"),
    "dim": MissionCase("missions/lab_a_to_i.yaml", ("sim.camera.brightness=0.5",), 5,
                       "lab A→I at half the light"),
    "small": MissionCase("missions/small_4x4.yaml", (), 5, "4x4 grid, 300 mm edges, A→P"),
    "latency": MissionCase("missions/lab_a_to_i.yaml", ("sim.camera.latency_ms=2000",), 5,
                           "lab A→I with 2 s of camera latency"),
    "fast900": MissionCase("missions/lab_a_to_i.yaml", ("control.speed_mm_s=900",), 5,
                           "lab A→I at 900 mm/s"),
}

_LAB = "missions/lab_a_to_i.yaml"
#: The disturbed scenarios (issue #24's sweep classes): the lab's errors turned up one at a
#: time, 4 seeds each (`--disturbed`). SUCCESS more than 50 mm off must never happen.
DISTURBED: dict[str, MissionCase] = {
    "high40": MissionCase(_LAB, ("sim.camera.height_error_mm=40",), 4, "camera 40 mm higher"),
    "low40": MissionCase(_LAB, ("sim.camera.height_error_mm=-40",), 4, "camera 40 mm lower"),
    "pitch8": MissionCase(_LAB, ("sim.camera.pitch_error_deg=8",), 4, "camera 8° further down"),
    "pitch-8": MissionCase(_LAB, ("sim.camera.pitch_error_deg=-8",), 4, "camera 8° further up"),
    "yaw8": MissionCase(_LAB, ("sim.camera.yaw_error_deg=8",), 4, "camera turned 8° left"),
    "arrive230": MissionCase(_LAB, ("sim.camera.stamp=arrival",), 4,
                             "frames stamped on arrival, 230 ms latency"),
    "arrive1s": MissionCase(_LAB, ("sim.camera.stamp=arrival", "sim.camera.latency_ms=1000"),
                            4, "frames stamped on arrival, 1 s latency"),
    "slip400": MissionCase(_LAB, ("sim.body.traction_mm_s2=400",), 4,
                           "wheels slip beyond 400 mm/s² (a dusty floor)"),
    "dark035": MissionCase(_LAB, ("sim.camera.brightness=0.35",), 4, "0.35 of the light"),
    "dark030": MissionCase(_LAB, ("sim.camera.brightness=0.3",), 4, "0.3 of the light"),
    "noise80": MissionCase(_LAB, ("sim.camera.noise_std=80",), 4, "pixel noise std 80"),
    "badday900": MissionCase("missions/lab_bad_day.yaml", ("control.speed_mm_s=900",), 4,
                             "the bad day at 900 mm/s"),
    "long98": MissionCase("missions/floor50x50.yaml", (), 1,
                          "50x50 floor corner to corner: 98 m, one turn (~3 min wall)"),
}


#: Every row either table can run.
ALL: dict[str, MissionCase] = {**MISSIONS, **DISTURBED}


def trapezoid_s(distance: float, top: float, accel: float, decel: float) -> float:
    """Least time over `distance` from rest to rest under a speed and acceleration limit."""
    if distance <= 0:
        return 0.0
    ramp = top * top / 2.0 * (1.0 / accel + 1.0 / decel)
    if distance >= ramp:
        return distance / top + top / (2.0 * accel) + top / (2.0 * decel)
    peak = math.sqrt(2.0 * distance / (1.0 / accel + 1.0 / decel))
    return peak / accel + peak / decel


def kinematic_bound_s(mission: Mission, route: list[str]) -> float:
    """The least time the route takes under the mission's own limits: every straight run
    from rest to rest at `control.speed_mm_s`, accelerating at `accel_mm_s2` and braking at
    `decel_mm_s2`, every turn in place at `turn_speed_deg_s` and `turn_accel_deg_s2` (the
    lab mission at the defaults: 9.03 s). Nothing for seeing or settling."""
    cfg, grid = mission.control, mission.grid
    heading, run, total = float(mission.start.heading), 0.0, 0.0
    for a, b in zip(route, route[1:]):
        (xa, ya), (xb, yb) = grid.position(a), grid.position(b)
        h = math.degrees(math.atan2(yb - ya, xb - xa))
        turn = abs((h - heading + 180.0) % 360.0 - 180.0)
        if turn > 1.0:
            total += trapezoid_s(run, cfg.speed_mm_s, cfg.accel_mm_s2, cfg.decel_mm_s2)
            total += trapezoid_s(turn, cfg.turn_speed_deg_s, cfg.turn_accel_deg_s2,
                                 cfg.turn_accel_deg_s2)
            run = 0.0
        heading = h
        run += math.hypot(xb - xa, yb - ya)
    return total + trapezoid_s(run, cfg.speed_mm_s, cfg.accel_mm_s2, cfg.decel_mm_s2)


def mission_runs(case: MissionCase, seeds: int | None = None) -> list[dict]:
    """Run a missions-table case over its seeds: the figures of each run."""
    out = []
    for seed in range(1, (seeds or case.seeds) + 1):
        mission = load_mission(ROOT / case.mission, [*case.overrides, f"sim.seed={seed}"])
        scorer = LegScorer()
        wall = time.perf_counter()
        summary, _ = run_mission(mission, RunOptions(observers=[scorer]))
        j = summary.to_json()
        ct = np.concatenate([np.asarray(leg.cross_track_mm) for leg in scorer.legs
                             if leg.kind == "edge"] or [np.zeros(0)])
        out.append({
            "ok": summary.status == "SUCCESS", "reason": summary.reason,
            "time_s": summary.time_s, "wall_s": time.perf_counter() - wall,
            "rms_mm": float(np.sqrt(np.mean(ct ** 2))) if len(ct) else math.nan,
            "max_mm": float(np.max(np.abs(ct))) if len(ct) else math.nan,
            "final_mm": j.get("final_error_mm", math.nan),
            "turn_s": max((leg.duration_s for leg in scorer.legs if leg.kind == "turn"),
                          default=math.nan),
            "arrival": j.get("arrival"),
            "bound_s": kinematic_bound_s(mission, list(summary.route or []))
            if summary.status == "SUCCESS" else math.nan})
    return out


def mission_row(runs: list[dict]) -> dict:
    """A missions-table row from its runs."""
    def col(key: str) -> np.ndarray:
        return np.array([r[key] for r in runs], dtype=float)

    ok = [r for r in runs if r["ok"]]
    return {
        "ok": len(ok), "runs": len(runs),
        "time_s_mean": float(np.mean(col("time_s"))), "time_s_max": float(np.max(col("time_s"))),
        "rms_mm": float(np.nanmean(col("rms_mm"))), "max_mm": float(np.nanmax(col("max_mm"))),
        "final_mm_mean": float(np.nanmean(col("final_mm"))),
        "final_mm_worst": float(np.nanmax(col("final_mm"))),
        "turn_s_max": float(np.nanmax(col("turn_s"))) if np.any(np.isfinite(col("turn_s")))
        else math.nan,
        "success_off_50mm": sum(1 for r in ok if r["final_mm"] > 50.0),
        "unconfirmed": sum(1 for r in ok if r["arrival"] == "odometry"),
        "within_50mm": sum(1 for r in ok if r["final_mm"] <= 50.0),
        "time_vs_bound": float(np.nanmean([r["time_s"] / r["bound_s"] for r in ok]))
        if any(math.isfinite(r["bound_s"]) for r in ok) else math.nan,
        "wall_s": float(np.sum(col("wall_s"))),
    }


def missions_table(names: list[str], seeds: int | None, baseline: dict) -> dict[str, dict]:
    """Run and print the missions table beside the baseline's figures."""
    rows = {name: mission_row(mission_runs(ALL[name], seeds)) for name in names}
    print("tracking bench, missions: the mission tree on the simulator (default lab day unless "
          "the mission says otherwise); beside: the code before the motion work "
          f"({baseline.get('code', 'no baseline recorded')})")
    for name in names:
        print(f"  {name}: {ALL[name].about} ({ALL[name].seeds} seeds)")

    def f(v: float | None, spec: str) -> str:
        return format(v, spec) if v is not None and math.isfinite(v) else " " * len(
            format(0.0, spec))

    head = (f"{'mission':8} {'ok':>5} {'time s':>6} {'max':>6} {'rms mm':>6} {'max mm':>6} "
            f"{'final':>6} {'worst':>6} {'turn s':>6} {'<50mm':>5} {'>50mm':>5} {'bound×':>6} | "
            f"{'before':>6} "
            f"{'ok':>5} {'final':>6} {'worst':>6} {'time ×':>6}")
    print(head)
    print("-" * len(head))
    for name, r in rows.items():
        b = baseline.get("rows", {}).get(name)
        ratio = r["time_s_mean"] / b["time_s_mean"] if b else None
        before = (f"{f(b['time_s_mean'], '6.2f')} {b['ok']:>2}/{b['runs']:<2} "
                  f"{f(b['final_mm_mean'], '6.1f')} {f(b['final_mm_worst'], '6.1f')} "
                  f"{f(ratio, '6.2f')}") if b else ""
        print(f"{name:8} {r['ok']:>2}/{r['runs']:<2} {f(r['time_s_mean'], '6.2f')} "
              f"{f(r['time_s_max'], '6.2f')} {f(r['rms_mm'], '6.2f')} {f(r['max_mm'], '6.1f')} "
              f"{f(r['final_mm_mean'], '6.1f')} {f(r['final_mm_worst'], '6.1f')} "
              f"{f(r['turn_s_max'], '6.2f')} {r['within_50mm']:>5} {r['success_off_50mm']:>5} "
              f"{f(r['time_vs_bound'], '6.2f')} | {before}")
    return rows


@dataclass
class Run:
    """One scored run."""

    ok: bool
    legs: list[ScoredMotion]
    status: str
    wall_s: float
    virtual_s: float
    final_error_mm: float = math.nan

    @property
    def edges(self) -> list[ScoredMotion]:
        return [leg for leg in self.legs if leg.kind == "edge"]

    @property
    def turns(self) -> list[ScoredMotion]:
        return [leg for leg in self.legs if leg.kind == "turn"]


def run_once(name: str, speed: float, compensate: bool, seed: int) -> Run:
    """Run one scenario through the executive at `speed`; scored by ground truth."""
    sc = SCENARIOS[name]
    mission: Mission = load_mission(sc.mission, [*sc.overrides, f"sim.seed={seed}"])
    control = dataclasses.replace(mission.control, speed_mm_s=speed,
                                  latency_compensation=compensate)
    mission = dataclasses.replace(mission, control=control)
    scorer = LegScorer()
    wall = time.perf_counter()
    summary, _ = run_mission(mission, RunOptions(observers=[scorer]))
    wall = time.perf_counter() - wall
    ok = summary.status == "SUCCESS" and len(scorer.legs) >= sc.legs \
        and all(leg.ok for leg in scorer.legs)
    final = summary.to_json().get("final_error_mm")
    return Run(ok, scorer.legs, summary.status, wall, summary.time_s,
               math.nan if final is None else float(final))


def _cross_track(r: Run) -> np.ndarray:
    return np.concatenate([np.asarray(leg.cross_track_mm) for leg in r.edges] or [np.zeros(0)])


def _worst(values: list[float]) -> float:
    return max(values, key=abs) if values else math.nan


@dataclass(frozen=True)
class Column:
    """One figure of a table row: over the runs of a cell."""

    key: str
    head: str
    fmt: str
    value: Callable[[list[Run]], float]


def _rms(runs: list[Run]) -> float:
    return float(np.mean([np.sqrt(np.mean(_cross_track(r) ** 2)) for r in runs]))


def _max(runs: list[Run]) -> float:
    return float(np.max([np.max(np.abs(_cross_track(r))) for r in runs]))


def _stops(runs: list[Run]) -> list[float]:
    return [_worst([leg.stop_error_mm for leg in r.edges if leg.stop_error_mm is not None])
            for r in runs]


def _turn(runs: list[Run]) -> float:
    errs = [abs(leg.heading_error_deg) for r in runs for leg in r.turns
            if leg.heading_error_deg is not None]
    return max(errs) if errs else math.nan


def _time(runs: list[Run]) -> float:
    return float(np.mean([r.legs[-1].t_end - r.legs[0].t_start if r.legs and r.legs[-1].t_end
                          is not None else math.nan for r in runs]))


#: The table's figures, in order (`ok`, `ratio` and `sim×` are added around them).
COLUMNS: list[Column] = [
    Column("rms_mm", "rms mm", "7.2f", _rms),
    Column("max_mm", "max mm", "7.2f", _max),
    Column("stop_mm_mean_abs", "|stop| mm", "9.1f",
           lambda runs: float(np.mean([abs(s) for s in _stops(runs)]))),
    Column("stop_mm_worst", "worst", "7.1f", lambda runs: _worst(_stops(runs))),
    Column("turn_err_deg_max", "turn°", "6.2f", _turn),
    Column("time_s", "time s", "7.2f", _time),
    Column("final_mm_mean", "final mm", "8.1f",
           lambda runs: float(np.mean([r.final_error_mm for r in runs]))),
    Column("final_mm_worst", "worst", "6.1f",
           lambda runs: float(np.max([r.final_error_mm for r in runs]))),
]


@dataclass
class Row:
    """One cell of the table: a scenario at one speed, compensation on or off."""

    scenario: str
    speed_mm_s: float
    compensation: bool
    ok: int
    runs: int
    values: dict[str, float] = field(default_factory=dict)
    wall_s: float = 0.0
    virtual_s: float = 0.0
    ratio_vs_20: float | None = None

    def to_json(self) -> dict:
        return {"scenario": self.scenario, "speed_mm_s": self.speed_mm_s,
                "compensation": self.compensation, "ok": self.ok, "runs": self.runs,
                **self.values, "wall_s": self.wall_s, "virtual_s": self.virtual_s,
                "ratio_vs_20": self.ratio_vs_20}


def cell(name: str, speed: float, compensate: bool, seeds: int) -> Row:
    """Runs over seeds 1..n, reduced by every column."""
    runs = [run_once(name, speed, compensate, s) for s in range(1, seeds + 1)]
    return Row(name, speed, compensate, sum(r.ok for r in runs), len(runs),
               {c.key: c.value(runs) for c in COLUMNS},
               float(sum(r.wall_s for r in runs)), float(sum(r.virtual_s for r in runs)))


def stability(speeds: tuple[float, ...]) -> list[dict]:
    """Minimum stable lookahead per speed, compensation on and off, for the lab mission."""
    mission = load_mission(LAB)
    lag = mission.sim.body.tau_s
    latency = mission.sim.camera.latency_ms / 1000.0
    tick = 1.0 / mission.executive.tick_hz
    on = dataclasses.replace(mission.control, latency_compensation=True)
    off = dataclasses.replace(mission.control, latency_compensation=False)
    return [{
        "speed_mm_s": v,
        "min_L_compensated_mm": min_stable_lookahead(v, lag, effective_delay_s(on, latency, tick)),
        "min_L_uncompensated_mm": min_stable_lookahead(
            v, lag, effective_delay_s(off, latency, tick) + latency / 2.0),
        "lookahead_mm": mission.control.lookahead_mm,
    } for v in speeds]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", action="store_true",
                    help="the speed table (one edge and the lab route at 20-400 mm/s)")
    ap.add_argument("--quick", action="store_true", help="speeds: fewer speeds, one seed")
    ap.add_argument("--seeds", type=int, default=None,
                    help="seeds per row (default: the mission's, 3 for the speeds)")
    ap.add_argument("--mission", action="append", choices=list(ALL),
                    help="run only these missions (default: all of the missions table)")
    ap.add_argument("--disturbed", action="store_true",
                    help="the disturbed scenarios (issue #24's sweep classes) instead")
    ap.add_argument("--scenario", action="append", choices=list(SCENARIOS),
                    help="speeds: run only these scenarios (default: all)")
    ap.add_argument("--speed", type=float, action="append",
                    help="speeds: run only at these cruise speeds, mm/s (default: 20 to 400)")
    ap.add_argument("--baseline", default=str(ROOT / "bench" / "baseline_honest_done.json"),
                    help="figures of the code before (a --record file)")
    ap.add_argument("--record", help="write the missions table's figures to this file")
    ap.add_argument("--json", action="store_true", help="print the rows as one JSON object")
    args = ap.parse_args(argv)
    if not args.speeds:
        base_path = Path(args.baseline)
        baseline = json.loads(base_path.read_text()) if base_path.is_file() else {}
        t0 = time.perf_counter()
        names = args.mission or list(DISTURBED if args.disturbed else MISSIONS)
        if args.json:
            import contextlib
            import io
            with contextlib.redirect_stdout(io.StringIO()):
                rows = missions_table(names, args.seeds, baseline)
        else:
            rows = missions_table(names, args.seeds, baseline)
        total = time.perf_counter() - t0
        if args.record:
            Path(args.record).write_text(json.dumps({"code": str(CODE), "rows": rows},
                                                    indent=1) + "\n")
        if args.json:
            print(json.dumps({"rows": rows, "baseline": baseline, "bench_wall_s": total}))
        else:
            print(f"\nbench wall time {total:.1f} s")
        return 0
    speeds = tuple(args.speed) if args.speed else QUICK_SPEEDS if args.quick else SPEEDS
    seeds = args.seeds or (1 if args.quick else 3)
    names = args.scenario or list(SCENARIOS)
    t0 = time.perf_counter()
    rows = [cell(name, v, comp, seeds) for name in names for comp in (True, False)
            for v in speeds]
    base = {(r.scenario, r.compensation): r.values["time_s"] for r in rows
            if r.speed_mm_s == 20.0}
    for r in rows:
        ref = base.get((r.scenario, r.compensation))
        r.ratio_vs_20 = ref / r.values["time_s"] if ref else None
    stab = stability(speeds)
    total = time.perf_counter() - t0
    if args.json:
        print(json.dumps({"rows": [r.to_json() for r in rows], "stability": stab,
                          "seeds": seeds, "bench_wall_s": total}))
        return 0
    mission = load_mission(LAB)
    print(f"tracking bench: the mission tree on the simulator, lab grid, default latency "
          f"{mission.sim.camera.latency_ms:.0f} ms, velocity lag "
          f"{mission.sim.body.tau_s * 1000:.0f} ms, tick {1000 / mission.executive.tick_hz:.0f} "
          f"ms, {seeds} seed(s) per row")
    for name in names:
        print(f"  {name}: {SCENARIOS[name].about}")
    head = (f"{'scenario':8} {'comp':4} {'v mm/s':>6} {'ok':>4} "
            + " ".join(f"{c.head:>{len(format(0.0, c.fmt))}}" for c in COLUMNS)
            + f" {'×20mm/s':>8} {'sim×':>6}")
    print(head)
    print("-" * len(head))
    for r in rows:
        figures = " ".join("" .rjust(len(format(0.0, c.fmt))) if math.isnan(r.values[c.key])
                           else format(r.values[c.key], c.fmt) for c in COLUMNS)
        ratio = f"{r.ratio_vs_20:8.2f}" if r.ratio_vs_20 else " " * 8
        print(f"{r.scenario:8} {'on' if r.compensation else 'off':4} {r.speed_mm_s:6.0f} "
              f"{r.ok:>2}/{r.runs} {figures} {ratio} "
              f"{r.virtual_s / max(r.wall_s, 1e-9):6.0f}")
    print()
    print("minimum stable lookahead (mm), velocity lag "
          f"{mission.sim.body.tau_s * 1000:.0f} ms; without compensation the delay is latency "
          "+ tick/2 + half a frame period (zero-order hold):")
    for s in stab:
        print(f"  {s['speed_mm_s']:5.0f} mm/s: compensated {s['min_L_compensated_mm']:6.1f}  "
              f"uncompensated {s['min_L_uncompensated_mm']:6.1f}  (configured "
              f"{s['lookahead_mm']:.0f})")
    print(f"\nbench wall time {total:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
