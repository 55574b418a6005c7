"""`gridbt calib check`: drive one straight line of the grid and back, and report what the
run measured of its own camera (the calibration's self-check and the frame delay)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from gridbt.errors import InputError
from gridbt.mission.loading import Mission, load_mission

#: at most this many edges straight ahead (more nodes: more sightings; a 3x3 lab: 2)
MAX_EDGES = 3


def line_ahead(mission: Mission) -> list[str]:
    """The nodes straight ahead of the mission's start along its heading (the start first,
    at most MAX_EDGES edges, on edges of the grid)."""
    grid, start = mission.grid, mission.start
    heading = math.radians(start.heading)
    out = [start.node]
    while len(out) <= MAX_EDGES:
        here = grid.position(out[-1])
        nxt = None
        for e in grid.out_edges(out[-1]):
            there = grid.position(e.dst)
            a = math.atan2(there[1] - here[1], there[0] - here[0])
            if abs(math.remainder(a - heading, 2 * math.pi)) < math.radians(5.0):
                nxt = e.dst
                break
        if nxt is None or nxt in out:
            break
        out.append(nxt)
    if len(out) < 2:
        raise InputError(f"no edge straight ahead of {start.node} (heading "
                         f"{start.heading:g}°): calib check drives one straight line and back")
    return out


def check_mission(path: str | Path, overrides: list[str] | None = None
                  ) -> tuple[Mission, list[str]]:
    """The mission that drives from the start to the end of the line ahead and back (the
    mission's grid, robot and camera; its own stops and goal are not driven)."""
    base = load_mission(path, overrides)
    line = line_ahead(base)
    far, home = line[-1], line[0]
    mission = load_mission(path, [*(overrides or []), f"stops=[{{node: {far}}}]",
                                  f"goal={{node: {home}}}"])
    return mission, line


def report(summary: Any) -> dict[str, Any]:
    """The self-check's figures from a run's summary (for the command's output)."""
    j = summary.to_json()
    return {"status": j["status"], "reason": j["reason"], "route": j["route"],
            "calibration_check": j.get("calibration_check"),
            "frame_delay_ms": j.get("frame_delay_ms"), "frame_delay": j.get("frame_delay"),
            "detail": j.get("detail")}
