"""Tracking benchmark: the mission tree on the simulator at 20 mm/s (the original) up to 400.

Each scenario is a mission run through the real executive (`gridbt.runner.run_mission`):
the tree's skills do the per-frame work (every camera frame through `detect_line`, the
controllers of gridbt.control); a `gridbt.scoring.LegScorer` observer scores every edge
and turn against the simulator's ground truth. Default camera latency (230 ± 20 ms, 3 %
spikes to ~480 ms), latency compensation on and off.

Columns: cross-track RMS and max (mm, over every tick on every edge), stop error at the
end node (mm along the edge, + = past it), turn heading error (deg), completion time
(clock s, first leg's start to last leg's end), the final error (mm, ground truth: the
robot at rest to the true goal node; mean and worst over seeds) and the ratio of the run
at 20 mm/s to this one (> 1 = faster than the original). The scenarios run at the
simulator's default lab day and on `missions/lab_bad_day.yaml`. Several seeds per cell,
averaged (max over seeds for the max columns). The last lines give the minimum stable pure-pursuit
lookahead (Ollero & Heredia with delay) per speed.

Scenarios and columns are tables (`SCENARIOS`, `COLUMNS`): a new scenario is one entry
(a mission file and `--set` overrides), a new figure one column over the scored legs.

Run: `.venv/bin/python bench/tracking.py [--quick] [--seeds N] [--scenario NAME]...
[--speed MM_S]... [--json]`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gridbt.control import effective_delay_s, min_stable_lookahead  # noqa: E402
from gridbt.mission import Mission, load_mission  # noqa: E402
from gridbt.runner import RunOptions, run_mission  # noqa: E402
from gridbt.scoring import Leg, LegScorer  # noqa: E402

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


@dataclass
class Run:
    """One scored run."""

    ok: bool
    legs: list[Leg]
    status: str
    wall_s: float
    virtual_s: float
    final_error_mm: float = math.nan

    @property
    def edges(self) -> list[Leg]:
        return [leg for leg in self.legs if leg.kind == "edge"]

    @property
    def turns(self) -> list[Leg]:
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
    ap.add_argument("--quick", action="store_true", help="fewer speeds, one seed")
    ap.add_argument("--seeds", type=int, default=None, help="seeds per cell (default 3)")
    ap.add_argument("--scenario", action="append", choices=list(SCENARIOS),
                    help="run only these scenarios (default: all)")
    ap.add_argument("--speed", type=float, action="append",
                    help="run only at these cruise speeds, mm/s (default: 20 to 400)")
    ap.add_argument("--json", action="store_true", help="print the rows as one JSON object")
    args = ap.parse_args(argv)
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
