"""`gridbt run --plot`: the run on the grid, and speed and cross-track over time.

Top panel: the taped grid, blocked edges (dotted), obstacles, the routes planned (the one
finished or being driven solid; every abandoned one dashed, the last one too when its
re-plan found no route), the path driven, start and goal, and the events where they
happened. Events at one place share one label; labels are placed where they overlap no
other label, node name or legend. The legend lists every kind of mark and sits to the
right of the grid, off it. Bottom panel: measured and commanded speed and the
cross-track error (ground truth in the simulator, the camera's line offset on the robot)
against mission time, with the same events as vertical lines.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gridbt.errors import InputError
from gridbt.world.grid import Grid

#: The events a plot shows, and their short label.
EVENT_LABELS = {"guard": None, "failure": None, "obstacle": "obstacle", "blocked": "blocked",
                "replanned": "re-planned", "no route": "no route", "paused": "paused",
                "resumed": "resumed", "line lost": "line lost", "contact": "contact"}
#: Events closer than this share one label on the grid panel, mm.
SAME_PLACE_MM = 150.0


@dataclass
class Timeline:
    """Per-tick series for the time panel, all the same length as `t_s` (mission seconds)."""

    t_s: list[float]
    speed_mm_s: list[float]
    setpoint_mm_s: list[float]
    cross_track_mm: list[float]
    #: what the red series is, one name on its axis and in the legend: the simulator's
    #: ground-truth cross-track error, or on the robot the camera's line offset
    cross_track_name: str = "cross-track"
    cross_track_source: str = "ground truth"

    @property
    def cross_track_label(self) -> str:
        """The legend's entry: `cross-track (ground truth)`, `line offset (camera)`."""
        return f"{self.cross_track_name} ({self.cross_track_source})"


@dataclass
class RunPicture:
    """Everything one run's figure shows (plain values: the plot knows nothing of the run)."""

    grid: Grid
    routes: list[list[str]]
    driven: list[tuple[float, float]]
    events: list[dict[str, Any]]
    event_xy: list[tuple[float, float] | None]
    title: str
    driven_label: str = "driven (ground truth)"
    obstacles: list[Any] = field(default_factory=list)
    last_abandoned: bool = False     # the last route too was given up (no route after it)
    start: str | None = None
    goal: str | None = None
    timeline: Timeline | None = None
    start_time: float = 0.0          # time of mission time 0 in the events' `t` (0: they
                                     # carry mission time, as the executive's do)
    #: per route, whether it was given up for a re-plan (None: every route but the last)
    abandoned: list[bool] | None = None
    stops: list[str] = field(default_factory=list)   # a mission's stops, in visit order


def event_text(ev: dict[str, Any]) -> str | None:
    """The short label of an event, or None when the plot does not show it."""
    kind = ev.get("event")
    if kind not in EVENT_LABELS:
        return None
    if kind in ("guard", "failure"):
        return str(ev.get("reason") or kind)
    if kind in ("blocked", "obstacle") and ev.get("edge"):
        return f"{EVENT_LABELS[kind]} {'–'.join(ev['edge'])}"
    return EVENT_LABELS[kind]


def _groups(pic: RunPicture) -> list[tuple[tuple[float, float], list[str]]]:
    """Events with a place, grouped by place: (xy, ['5.7 s obstacle D–G', ...])."""
    groups: list[tuple[tuple[float, float], list[str]]] = []
    for ev, xy in zip(pic.events, pic.event_xy, strict=True):
        text = event_text(ev)
        if text is None or xy is None:
            continue
        line = f"{ev['t'] - pic.start_time:.1f} s {text}"
        for at, lines in groups:
            if math.dist(at, xy) <= SAME_PLACE_MM:
                if line not in lines:
                    lines.append(line)
                break
        else:
            groups.append((xy, [line]))
    return groups


def _overlaps(a: Any, b: Any) -> bool:
    result: bool = a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1
    return result


class _Placer:
    """Puts annotations where their box overlaps nothing placed before (display coords)."""

    OFFSETS = [(8, 8), (8, -8), (-8, 8), (-8, -8), (14, 0), (-14, 0), (0, 16), (0, -16),
               (24, 24), (24, -24), (-24, 24), (-24, -24), (40, 0), (-40, 0), (0, 36),
               (0, -36)]

    def __init__(self, fig: Any, ax: Any) -> None:
        self.fig, self.ax = fig, ax
        self.renderer = fig.canvas.get_renderer()
        self.taken: list[Any] = []
        self.inside = ax.get_window_extent(self.renderer)

    def block(self, artist: Any) -> None:
        self.taken.append(artist.get_window_extent(self.renderer))

    def place(self, text: str, xy: tuple[float, float], **style: Any) -> Any:
        best = None
        for dx, dy in self.OFFSETS:
            ann = self.ax.annotate(text, xy, textcoords="offset points", xytext=(dx, dy),
                                   ha="left" if dx >= 0 else "right",
                                   va="bottom" if dy >= 0 else "top", **style)
            box = ann.get_window_extent(self.renderer)
            clear = not any(_overlaps(box, t) for t in self.taken)
            fits = (box.x0 >= self.inside.x0 and box.x1 <= self.inside.x1
                    and box.y0 >= self.inside.y0 and box.y1 <= self.inside.y1)
            if clear and fits:
                self.taken.append(box)
                return ann
            if best is None:
                best = (dx, dy)
            ann.remove()
        dx, dy = best or (8, 8)
        ann = self.ax.annotate(text, xy, textcoords="offset points", xytext=(dx, dy), **style)
        self.taken.append(ann.get_window_extent(self.renderer))
        return ann


def figure_run(pic: RunPicture) -> Any:
    """The run's matplotlib Figure (Agg): the grid panel and, with a timeline, the time panel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch, Rectangle

    grid = pic.grid
    if pic.timeline is not None:
        fig, (ax, tx) = plt.subplots(2, 1, figsize=(9, 9.6), dpi=110,
                                     gridspec_kw={"height_ratios": [3, 1.2]})
    else:
        fig, ax = plt.subplots(figsize=(9, 7.5), dpi=110)
        tx = None
    handles: list[Any] = []
    blocked = set(grid.blocked)
    tape: dict[str, Any] = dict(color="#d62728", lw=2.5, alpha=0.35)
    for e in grid.edges():
        (x1, y1), (x2, y2) = grid.position(e.src), grid.position(e.dst)
        ax.plot([x1, x2], [y1, y2], zorder=1, **tape)
    handles.append(Line2D([], [], label="tape (grid edge)", **tape))
    for a, b in sorted(blocked):
        (x1, y1), (x2, y2) = grid.position(a), grid.position(b)
        ax.plot([x1, x2], [y1, y2], color="black", lw=1.5, ls=":", zorder=2)
    if blocked:
        handles.append(Line2D([], [], color="black", lw=1.5, ls=":", label="blocked edge"))
    closed = set(grid.closed) - blocked
    for a, b in sorted(closed):
        (x1, y1), (x2, y2) = grid.position(a), grid.position(b)
        ax.plot([x1, x2], [y1, y2], color="tab:purple", lw=1.5, ls="--", zorder=2)
    if closed:
        handles.append(Line2D([], [], color="tab:purple", lw=1.5, ls="--",
                              label="closed edge"))
    for ob in pic.obstacles:
        if ob.shape == "box":
            w, h = ob.size_mm
            ax.add_patch(Rectangle((ob.center_mm[0] - w / 2, ob.center_mm[1] - h / 2), w, h,
                                   color="grey", alpha=0.6, zorder=3))
        else:
            ax.add_patch(Circle(tuple(ob.center_mm), ob.radius_mm, color="grey", alpha=0.6,
                                zorder=3))
    if pic.obstacles:
        handles.append(Patch(color="grey", alpha=0.6, label="obstacle"))
    kept: dict[str, Any] = dict(color="tab:blue", lw=6, alpha=0.3, ls="-")
    dropped: dict[str, Any] = dict(color="tab:orange", lw=4, alpha=0.45, ls="--")
    n_dropped = 0
    for i, route in enumerate(pic.routes):
        if len(route) < 2:
            continue
        xs, ys = zip(*(grid.position(n) for n in route), strict=True)
        abandoned = ((pic.abandoned[i] if pic.abandoned is not None else i < len(pic.routes) - 1)
                     or (i == len(pic.routes) - 1 and pic.last_abandoned))
        n_dropped += abandoned
        ax.plot(xs, ys, zorder=2, **(dropped if abandoned else kept))
    if pic.routes and len(pic.routes[-1]) >= 2 and not pic.last_abandoned:
        handles.append(Line2D([], [], label="planned route", **kept))
    if n_dropped:
        handles.append(Line2D([], [], label="abandoned route" + ("s" if n_dropped > 1 else ""),
                              **dropped))
    if pic.driven:
        xs, ys = zip(*pic.driven, strict=True)
        ax.plot(xs, ys, color="black", lw=1.2, zorder=4)
        handles.append(Line2D([], [], color="black", lw=1.2, label=pic.driven_label))
    for node, marker, colour, label in ((pic.start, "o", "tab:green", "start"),
                                        (pic.goal, "*", "gold", "goal")):
        if node is not None:
            ax.plot(*grid.position(node), marker=marker, color=colour, ms=13, mec="black",
                    zorder=5, ls="")
            handles.append(Line2D([], [], marker=marker, color=colour, mec="black", ms=10,
                                  ls="", label=f"{label} {node}"))
    for number, node in enumerate(pic.stops, start=1):
        x, y = grid.position(node)
        ax.annotate(str(number), (x, y), xytext=(9, -13), textcoords="offset points",
                    fontsize=8, color="white", zorder=7, ha="center", va="center",
                    bbox=dict(boxstyle="circle,pad=0.25", fc="tab:purple", ec="none"))
    if pic.stops:
        handles.append(Line2D([], [], marker="o", color="tab:purple", ls="", ms=8,
                              label="stops, in order: " + " ".join(pic.stops)))
    groups = _groups(pic)
    for xy, _ in groups:
        ax.plot(*xy, marker="X", color="crimson", ms=9, zorder=6)
    if groups:
        handles.append(Line2D([], [], marker="X", color="crimson", ms=8, ls="",
                              label="event (time, what)"))
    ax.set_aspect("equal")
    ax.set_xlabel("x east (mm)")
    ax.set_ylabel("y north (mm)")
    ax.set_title(pic.title)
    ax.grid(alpha=0.2)
    ax.margins(0.12)
    legend = ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                       fontsize=8, framealpha=0.9, borderaxespad=0.0)
    if tx is not None:
        _time_panel(tx, pic)
    fig.tight_layout()
    fig.canvas.draw()
    placer = _Placer(fig, ax)
    placer.block(legend)
    for line in ax.get_lines():
        if line.get_marker() in ("X", "o", "*"):
            placer.block(line)
    small = len(grid) > 30
    for name in grid.names:
        if small and name not in {pic.start, pic.goal} | {n for r in pic.routes for n in r}:
            continue  # on a big grid only the nodes the routes use are named
        placer.place(name, grid.position(name), fontsize=7 if small else 9)
    for xy, lines in groups:
        placer.place("\n".join(lines), xy, fontsize=7, color="crimson",
                     bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="crimson", alpha=0.85))
    if tx is not None:
        _label_times(fig, tx, pic)
    return fig


def _time_panel(tx: Any, pic: RunPicture) -> None:
    """Speed (left axis) and cross-track or line offset (right axis, named as in the
    legend) against time, events as lines."""
    tl = pic.timeline
    assert tl is not None
    tx.plot(tl.t_s, tl.speed_mm_s, color="tab:blue", lw=1.2, label="speed, measured")
    tx.plot(tl.t_s, tl.setpoint_mm_s, color="tab:blue", lw=1.0, ls="--", alpha=0.7,
            label="speed, set-point")
    tx.set_xlabel("mission time (s)")
    tx.set_ylabel("speed (mm/s)", color="tab:blue")
    tx.grid(alpha=0.2)
    ct = tx.twinx()
    ct.plot(tl.t_s, tl.cross_track_mm, color="tab:red", lw=1.0, label=tl.cross_track_label)
    ct.set_ylabel(f"{tl.cross_track_name} (mm)", color="tab:red")
    for t, _ in time_marks(pic):
        tx.axvline(t, color="crimson", lw=0.8, ls=":", alpha=0.8)
    lines = tx.get_lines()[:2] + ct.get_lines()[:1]
    tx.legend(lines, [ln.get_label() for ln in lines], loc="upper left",
              bbox_to_anchor=(1.1, 1.0), fontsize=8, borderaxespad=0.0)


def time_marks(pic: RunPicture) -> list[tuple[float, str]]:
    """(mission time, label) of the events the time panel marks."""
    out = []
    for ev in pic.events:
        text = event_text(ev)
        if text is not None:
            out.append((ev["t"] - pic.start_time, text))
    return out


def _label_times(fig: Any, tx: Any, pic: RunPicture) -> None:
    """Event labels along the top of the time panel, each on the highest row it fits."""
    renderer = fig.canvas.get_renderer()
    rows: list[list[Any]] = []
    for t, text in time_marks(pic):
        for level in range(12):
            ann = tx.annotate(text, (t, 1.0), xycoords=("data", "axes fraction"),
                              xytext=(2, -3 - 9 * level), textcoords="offset points",
                              fontsize=6.5, color="crimson", va="top",
                              bbox=dict(boxstyle="square,pad=0.05", fc="white", ec="none",
                                        alpha=0.7))
            box = ann.get_window_extent(renderer)
            while len(rows) <= level:
                rows.append([])
            if not any(_overlaps(box, other) for other in rows[level]):
                rows[level].append(box)
                break
            ann.remove()


def plot_run(path: str | Path, pic: RunPicture) -> None:
    """Write the figure as PNG (or any matplotlib format by suffix)."""
    import matplotlib.pyplot as plt

    fig = figure_run(pic)
    try:
        fig.savefig(path, bbox_inches="tight")
    except (OSError, ValueError) as exc:
        raise InputError(f"--plot {path}: cannot write: {exc}") from None
    finally:
        plt.close(fig)
