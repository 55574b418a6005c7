"""`gridbt run --plot`: grid, tape, planned and abandoned routes, the driven path, events."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gridbt.errors import InputError
from gridbt.grid import Grid


def plot_run(path: str | Path, grid: Grid, routes: list[list[str]],
             driven: list[tuple[float, float]], events: list[dict[str, Any]],
             event_xy: list[tuple[float, float] | None], title: str,
             driven_label: str = "driven (ground truth)",
             obstacles: list[Any] | None = None) -> None:
    """Write a PNG (or any matplotlib format by suffix) of one mission run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    fig, ax = plt.subplots(figsize=(7, 7), dpi=110)
    for e in grid.edges():
        (x1, y1), (x2, y2) = grid.position(e.src), grid.position(e.dst)
        ax.plot([x1, x2], [y1, y2], color="#d62728", lw=2.5, alpha=0.35, zorder=1)
    for a, b in grid.blocked:
        (x1, y1), (x2, y2) = grid.position(a), grid.position(b)
        ax.plot([x1, x2], [y1, y2], color="black", lw=1.5, ls=":", zorder=2)
    for name in grid.names:
        x, y = grid.position(name)
        ax.annotate(name, (x, y), textcoords="offset points", xytext=(6, 6), fontsize=9)
    for ob in obstacles or []:
        if ob.shape == "box":
            w, h = ob.size_mm
            ax.add_patch(Rectangle((ob.center_mm[0] - w / 2, ob.center_mm[1] - h / 2), w, h,
                                   color="grey", alpha=0.6, zorder=3))
        else:
            ax.add_patch(Circle(tuple(ob.center_mm), ob.radius_mm, color="grey", alpha=0.6,
                                zorder=3))
    for i, route in enumerate(routes):
        if len(route) < 2:
            continue
        xs, ys = zip(*(grid.position(n) for n in route))
        last = i == len(routes) - 1
        ax.plot(xs, ys, color="tab:blue" if last else "tab:orange", lw=6 if last else 4,
                alpha=0.3, ls="-" if last else "--", zorder=2,
                label="planned route" if last else ("abandoned route" if i == 0 else None))
    if driven:
        xs, ys = zip(*driven)
        ax.plot(xs, ys, color="black", lw=1.2, zorder=4, label=driven_label)
    stacked: dict[tuple[int, int], int] = {}
    for ev, xy in zip(events, event_xy):
        if xy is None:
            continue
        spot = (round(xy[0] / 100), round(xy[1] / 100))
        k = stacked[spot] = stacked.get(spot, -1) + 1  # labels at one spot stack downwards
        ax.plot(*xy, marker="X", color="crimson", ms=9, zorder=5)
        ax.annotate(ev.get("reason") or ev["event"], xy, textcoords="offset points",
                    xytext=(8, -12 - 10 * k), fontsize=8, color="crimson")
    ax.set_aspect("equal")
    ax.set_xlabel("x east (mm)")
    ax.set_ylabel("y north (mm)")
    ax.set_title(title)
    ax.grid(alpha=0.2)
    ax.margins(0.1)
    ax.legend(loc="best", fontsize=8, framealpha=0.8)
    try:
        fig.savefig(path, bbox_inches="tight")
    except (OSError, ValueError) as exc:
        raise InputError(f"--plot {path}: cannot write: {exc}") from None
    finally:
        plt.close(fig)
