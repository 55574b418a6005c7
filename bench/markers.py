"""Marker bench: reading node markers (gridbt.perception.markers) at 160x120 and 640x480.

One marker (AprilTag 36h11, `--side` mm, default the grid files' 150) on a bare floor,
the lab camera (its calibration, scaled to each resolution) at the robot's origin facing
+x; the marker is put straight ahead at distances from 250 mm to 2 m, turned on the floor
by 0-45° and moved off the camera's axis (bearing) by 0-20°. Rendered by gridbt's renderer
(or MuJoCo's with `--renderer mujoco`), noise as the lab camera's. Printed per resolution
and turn: the distances (robot centre to marker centre, mm) at which the code is read in
every one of the bearings tried, the pose error there (mm, deg: what
`robot_pose_from` gives against the pose the frame was rendered at), and the time per
`read_markers` call (median, ms) with its ratio to 160x120's, measured in the same run.

Run: `.venv/bin/python bench/markers.py [--renderer mujoco] [--side MM] [--json]`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gridbt.hw.interfaces import Pose  # noqa: E402
from gridbt.hw.sim.render import render_view  # noqa: E402
from gridbt.hw.sim.settings import FloorSpec  # noqa: E402
from gridbt.perception.camera import load_default  # noqa: E402
from gridbt.perception.markers import read_markers, robot_pose_from  # noqa: E402
from gridbt.world.markers import Marker, PlacedMarker  # noqa: E402

DISTANCES = tuple(range(250, 2001, 50))
TURNS = (0.0, 15.0, 30.0, 45.0)
BEARINGS = (0.0, 10.0, 20.0)
RESOLUTIONS = ((160, 120), (640, 480))


def _visible(camera, x: float, y: float, half: float) -> bool:
    """All four corners of the marker's paper project inside the image."""
    for dx in (-half, half):
        for dy in (-half, half):
            uv = camera.project((x + dx, y + dy))
            if uv is None or not (0 <= uv[0] <= camera.width - 1
                                  and 0 <= uv[1] <= camera.height - 1):
                return False
    return True


def sweep(resolution: tuple[int, int], side: float, renderer: str) -> list[dict]:
    """Per turn: the distances read at every bearing, the pose errors and the read times."""
    camera = load_default().scaled_to(resolution)
    floor = FloorSpec(seed=5)
    rng = np.random.default_rng(0)
    mujoco = None
    rows = []
    for turn in TURNS:
        ok_at: list[int] = []
        pos_err: list[float] = []
        ang_err: list[float] = []
        times: list[float] = []
        for d in DISTANCES:
            read_all = True
            any_visible = False
            for bearing in BEARINGS:
                x, y = d * math.cos(math.radians(bearing)), d * math.sin(math.radians(bearing))
                if not _visible(camera, x, y, side * 0.63):
                    continue
                any_visible = True
                placed = PlacedMarker("apriltag_36h11", 7, (x, y), side, turn)
                if renderer == "mujoco":
                    from gridbt.hw.sim.mjrender import MujocoFloor

                    if mujoco is not None:
                        mujoco.close()
                    mujoco = MujocoFloor(floor, np.zeros((0, 2, 2)), markers=[placed],
                                         extent_mm=(-500.0, -1500.0, 2500.0, 1500.0))
                    img = mujoco.render_view(camera, Pose(), rng=rng, noise_std=3.0)
                else:
                    img = render_view(camera, Pose(), floor, None, rng=rng, noise_std=3.0,
                                      markers=[placed])
                t = time.perf_counter()
                seen = read_markers(img, camera)
                times.append(time.perf_counter() - t)
                hit = [s for s in seen if s.id == 7]
                if not hit:
                    read_all = False
                    continue
                pose = robot_pose_from(hit[0], Marker("X", 7, side, (0.0, 0.0), turn), (x, y))
                assert pose is not None
                pos_err.append(math.hypot(pose.x, pose.y))
                ang_err.append(abs((pose.phi_deg + 180.0) % 360.0 - 180.0))
            if any_visible and read_all:
                ok_at.append(d)
        rows.append({
            "resolution": f"{resolution[0]}x{resolution[1]}", "turn_deg": turn,
            "read_from_mm": min(ok_at) if ok_at else None,
            "read_to_mm": max(ok_at) if ok_at else None,
            "pos_err_median_mm": float(np.median(pos_err)) if pos_err else None,
            "pos_err_max_mm": float(np.max(pos_err)) if pos_err else None,
            "angle_err_max_deg": float(np.max(ang_err)) if ang_err else None,
            "read_ms_median": float(np.median(times) * 1000.0) if times else None,
            "frames": len(times)})
    if mujoco is not None:
        mujoco.close()
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--renderer", choices=("gridbt", "mujoco"), default="gridbt")
    ap.add_argument("--side", type=float, default=150.0, help="marker side, mm (150)")
    ap.add_argument("--json", action="store_true", help="print the rows as one JSON object")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows = [r for res in RESOLUTIONS for r in sweep(res, args.side, args.renderer)]
    base = np.median([r["read_ms_median"] for r in rows
                      if r["resolution"] == "160x120" and r["read_ms_median"] is not None])
    for r in rows:
        r["time_vs_160x120"] = (r["read_ms_median"] / base) if r["read_ms_median"] else None
    if args.json:
        print(json.dumps({"rows": rows, "side_mm": args.side, "renderer": args.renderer,
                          "bench_wall_s": time.perf_counter() - t0}))
        return 0
    print(f"marker bench: AprilTag 36h11, {args.side:g} mm, on the floor ahead of the lab "
          f"camera, frames by the {args.renderer} renderer; read at every bearing "
          f"{', '.join(f'{b:g}' for b in BEARINGS)}° in view")

    def f(v: float | None, spec: str) -> str:
        return format(v, spec) if v is not None else "-".rjust(len(format(0.0, spec)))

    head = (f"{'image':8} {'turn°':>5} {'read from':>9} {'to mm':>6} {'pos err':>7} "
            f"{'max mm':>6} {'max °':>5} {'read ms':>7} {'×160':>5}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['resolution']:8} {r['turn_deg']:5.0f} {f(r['read_from_mm'], '9.0f')} "
              f"{f(r['read_to_mm'], '6.0f')} {f(r['pos_err_median_mm'], '7.1f')} "
              f"{f(r['pos_err_max_mm'], '6.1f')} {f(r['angle_err_max_deg'], '5.2f')} "
              f"{f(r['read_ms_median'], '7.2f')} {f(r['time_vs_160x120'], '5.2f')}")
    print(f"\nbench wall time {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
