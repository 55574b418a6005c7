"""Physics bench: missions with the body moved by MuJoCo (`sim.physics: mujoco`) beside
the same seeds on gridbt's kinematic body model, measured in the same run.

Per mission (the lab A→I, the bad day, by default): runs that succeeded, simulated time
(mean, worst), the final error by ground truth (mm: mean, worst), SUCCESS runs more than
50 mm off, and the ratio of the mean times (MuJoCo's / gridbt's). The frames are gridbt's
renderer's either way (`--renderer mujoco` for MuJoCo's).

Run: `.venv/bin/python bench/physics.py [--seeds N] [--mission lab|badday]...
[--renderer mujoco] [--json]`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gridbt.app.runner import RunOptions, run_mission  # noqa: E402
from gridbt.mission.loading import load_mission  # noqa: E402

MISSIONS = {"lab": ROOT / "missions" / "lab_a_to_i.yaml",
            "badday": ROOT / "missions" / "lab_bad_day.yaml"}
PHYSICS = ("gridbt", "mujoco")


def runs(path: Path, physics: str, renderer: str, seeds: int) -> dict:
    """The figures of seeds 1..n of a mission on a body model."""
    rows = []
    for seed in range(1, seeds + 1):
        mission = load_mission(path, [f"sim.seed={seed}", f"sim.physics={physics}",
                                      f"sim.renderer={renderer}"])
        summary, ex = run_mission(mission, RunOptions())
        rows.append((summary.status == "SUCCESS", summary.time_s,
                     float(ex.final_truth["final_error_mm"])))
    ok, t, err = (np.array(c, dtype=float) for c in zip(*rows, strict=True))
    return {"ok": int(ok.sum()), "runs": seeds, "time_s_mean": float(t.mean()),
            "time_s_max": float(t.max()), "final_mm_mean": float(err.mean()),
            "final_mm_worst": float(err.max()),
            "success_off_50mm": int(np.sum((ok > 0) & (err > 50.0)))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--mission", action="append", choices=sorted(MISSIONS))
    ap.add_argument("--renderer", choices=("gridbt", "mujoco"), default="gridbt")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    names = args.mission or list(MISSIONS)
    wall = time.perf_counter()
    table = {name: {ph: runs(MISSIONS[name], ph, args.renderer, args.seeds) for ph in PHYSICS}
             for name in names}
    if args.json:
        print(json.dumps({"rows": table, "renderer": args.renderer, "seeds": args.seeds}))
        return 0
    print(f"physics bench: {args.seeds} seed(s) a mission, frames by the {args.renderer} "
          "renderer; the body moved by MuJoCo beside gridbt's kinematic model")
    print(f"{'mission':8} {'physics':8} {'ok':>6} {'time s':>7} {'max':>6} {'final':>6} "
          f"{'worst':>6} {'>50mm':>5} {'time ×':>6}")
    for name, row in table.items():
        base = row["gridbt"]["time_s_mean"]
        for ph, r in row.items():
            print(f"{name:8} {ph:8} {r['ok']:>3}/{r['runs']:<2} {r['time_s_mean']:7.2f} "
                  f"{r['time_s_max']:6.2f} {r['final_mm_mean']:6.1f} {r['final_mm_worst']:6.1f} "
                  f"{r['success_off_50mm']:>5} {r['time_s_mean'] / base:6.3f}")
    print(f"\nbench wall time {time.perf_counter() - wall:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
