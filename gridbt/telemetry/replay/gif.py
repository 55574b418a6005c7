"""`gridbt replay TRACE -o RUN.gif`: an animated picture of the map and the active behaviour.

For READMEs and slides: the grid, routes planned and abandoned, blocked edges,
obstacles, the path so far and the robot, one frame every few ticks (matplotlib,
written by Pillow).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gridbt.errors import InputError
from gridbt.telemetry.replay.run import ReplayRun

#: how each kind of route is drawn (see `route_states`): the one being driven, one a re-plan
#: gave up, and an earlier leg of a stop mission, finished
ROUTE_STYLE: dict[str, dict[str, Any]] = {
    "current": {"color": "tab:blue", "lw": 5, "alpha": 0.35, "ls": "-"},
    "abandoned": {"color": "tab:orange", "lw": 3, "alpha": 0.7, "ls": "--"},
    "done": {"color": "tab:blue", "lw": 2.5, "alpha": 0.25, "ls": "-"},
}


def frame_indices(run: ReplayRun, max_frames: int) -> list[int]:
    """Evenly spaced tick indices, first and last included, at most `max_frames`."""
    n = len(run.ticks)
    if n <= max_frames:
        return list(range(n))
    step = (n - 1) / (max_frames - 1)
    return sorted({round(k * step) for k in range(max_frames)})


def write_gif(run: ReplayRun, path: str | Path, max_frames: int = 90, fps: int = 8,
              size_in: float = 4.6, dpi: int = 80,
              progress: Callable[[int, int], None] | None = None) -> int:
    """Write the animation; returns the number of frames. `progress(done, total)` is called
    after each frame is drawn (a GIF of a long run takes many seconds)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.patches import Circle, Rectangle

    m = run.map
    nodes = {k: (float(v[0]), float(v[1])) for k, v in m["nodes"].items()}
    fig, ax = plt.subplots(figsize=(size_in, size_in), dpi=dpi)
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.02, top=0.9)
    for a, b in m["edges"]:
        ax.plot(*zip(nodes[a], nodes[b]), color="#d62728", lw=2, alpha=0.35, zorder=1)
    if len(nodes) <= 40:
        for name, (x, y) in nodes.items():
            ax.annotate(name, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=8)
    obstacle_patches = []
    for ob in m.get("obstacles") or []:
        cx, cy = ob["center_mm"]
        if ob["shape"] == "box":
            w, h = ob["size_mm"]
            patch: Any = Rectangle((cx - w / 2, cy - h / 2), w, h, color="grey", zorder=3)
        else:
            patch = Circle((cx, cy), ob["radius_mm"], color="grey", zorder=3)
        ax.add_patch(patch)
        obstacle_patches.append((patch, ob))
    routes_art: list[Any] = []
    blocked_art: list[Any] = []
    path_line, = ax.plot([], [], color="black", lw=1.2, zorder=4)
    radius = float(m.get("robot_radius_mm") or 200.0)
    robot = Circle((0, 0), radius, facecolor=(0.09, 0.75, 0.81, 0.3), edgecolor="#0c7c88",
                   zorder=5)
    ax.add_patch(robot)
    heading, = ax.plot([], [], color="#0c7c88", lw=2, zorder=6)
    xs = [p[0] for p in nodes.values()]
    ys = [p[1] for p in nodes.values()]
    pad = 400.0
    ax.set_xlim(min(xs) - pad, max(xs) + pad)
    ax.set_ylim(min(ys) - pad, max(ys) + pad)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    title = ax.set_title("", fontsize=9, loc="left")
    indices = frame_indices(run, max_frames)
    poses = [t.pose for t in run.ticks]
    drawn: dict[str, Any] = {"routes": -1, "blocked": None}

    def draw(i: int) -> list[Any]:
        tick = run.ticks[i]
        rec = tick.record
        routes = run.routes_at(i)
        if len(routes) != drawn["routes"]:
            drawn["routes"] = len(routes)
            for art in routes_art:
                art.remove()
            routes_art.clear()
            for route, state in zip(routes, run.route_states_at(i), strict=True):
                if len(route) < 2:
                    continue
                routes_art.extend(ax.plot(*zip(*(nodes[n] for n in route)), zorder=2,
                                          **ROUTE_STYLE[state]))
        blocked = run.blocked_at(i)
        if blocked != drawn["blocked"]:
            drawn["blocked"] = blocked
            for art in blocked_art:
                art.remove()
            blocked_art.clear()
            for a, b in blocked:
                blocked_art.extend(ax.plot(*zip(nodes[a], nodes[b]), color="black", lw=1.5,
                                           ls=":", zorder=2))
        for patch, ob in obstacle_patches:
            on = ob.get("appear_s", 0) <= rec["t"] and (ob.get("leave_s") is None
                                                        or rec["t"] < ob["leave_s"])
            patch.set_alpha(0.65 if on else 0.12)
        trail = [p for p in poses[: i + 1] if p is not None]
        if trail:
            path_line.set_data([p[0] for p in trail], [p[1] for p in trail])
        pose = tick.pose
        if pose is not None:
            robot.center = (pose[0], pose[1])
            phi = math.radians(pose[2] or 0.0)
            heading.set_data([pose[0], pose[0] + 1.4 * radius * math.cos(phi)],
                             [pose[1], pose[1] + 1.4 * radius * math.sin(phi)])
        title.set_text(f"{m.get('name', '')}\n{rec['t']:6.2f} s  {rec.get('active') or '–'}"
                       f"  [{rec.get('status', '')}]")
        return [path_line, robot, heading, title, *routes_art, *blocked_art]

    anim = FuncAnimation(fig, draw, frames=indices, blit=False, repeat=False)
    try:
        anim.save(str(path), writer=PillowWriter(fps=fps), progress_callback=None
                  if progress is None else lambda done, _: progress(done + 1, len(indices)))
    except (OSError, ValueError) as exc:
        raise InputError(f"-o {path}: cannot write: {getattr(exc, 'strerror', None) or exc}") \
            from None
    finally:
        plt.close(fig)
    return len(indices)
