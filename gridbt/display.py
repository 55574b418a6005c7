"""Live terminal display (rich): the tree with statuses, robot state, the route on a grid sketch.

Also reads operator keys from the terminal: space or `p` pauses/resumes, `q` quits.
"""

from __future__ import annotations

import os
import select
import sys
import threading
import time
from typing import TYPE_CHECKING, Any

import py_trees
from rich.console import Group
from rich.live import Live
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from gridbt.behaviours.context import Operator
from gridbt.grid import Grid

if TYPE_CHECKING:
    from gridbt.executive import Executive


def grid_sketch(grid: Grid, route: list[str], done_nodes: set[str],
                robot_xy: tuple[float, float] | None, cell: tuple[int, int] = (6, 2)) -> Text:
    """The grid as text: nodes, edges, the planned route highlighted, the robot as ●."""
    xs, ys = grid.xy[:, 0], grid.xy[:, 1]
    x0, y0 = float(xs.min()), float(ys.min())
    span = max(float(xs.max() - x0), float(ys.max() - y0), 1.0)
    step = span / max(1, round(span / 1000.0)) if span >= 1000 else span
    cols = int(round((xs.max() - x0) / step)) * cell[0] + 1
    rows = int(round((ys.max() - y0) / step)) * cell[1]
    if cols > 120 or rows > 60:
        return Text(f"grid {grid.name}: {len(grid)} nodes (too large to sketch)")
    canvas = [[" "] * (cols + 1) for _ in range(rows + 1)]
    style = [[""] * (cols + 1) for _ in range(rows + 1)]

    def at(x: float, y: float) -> tuple[int, int]:
        return (int(round((x - x0) / step * cell[0])),
                rows - int(round((y - y0) / step * cell[1])))

    route_edges = set(zip(route, route[1:]))
    for e in grid.edges():
        (c1, r1), (c2, r2) = at(*grid.position(e.src)), at(*grid.position(e.dst))
        on_route = (e.src, e.dst) in route_edges or (e.dst, e.src) in route_edges
        mark = "bold red" if on_route else "dim"
        if r1 == r2:
            for c in range(min(c1, c2) + 1, max(c1, c2)):
                canvas[r1][c], style[r1][c] = "─", mark
        elif c1 == c2:
            for r in range(min(r1, r2) + 1, max(r1, r2)):
                canvas[r][c1], style[r][c1] = "│", mark
    for name in grid.names:
        c, r = at(*grid.position(name))
        label = name[:2]
        for k, ch in enumerate(label):
            if c + k <= cols:
                canvas[r][c + k] = ch
                style[r][c + k] = "bold green" if name in done_nodes else (
                    "bold yellow" if name in route else "")
    if robot_xy is not None:
        c, r = at(*robot_xy)
        if 0 <= r <= rows and 0 <= c <= cols:
            canvas[r][c], style[r][c] = "●", "bold cyan"
    text = Text()
    for r in range(rows + 1):
        for c in range(cols + 1):
            text.append(canvas[r][c], style=style[r][c] or None)
        text.append("\n")
    return text


class KeyReader:
    """Reads single keys from a terminal in a background thread and drives the Operator."""

    def __init__(self, operator: Operator, stream=None) -> None:
        self.operator = operator
        self.stream = stream or sys.stdin
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._saved: list[Any] | None = None

    def start(self) -> None:
        if not self.stream.isatty():
            return
        import termios
        import tty

        fd = self.stream.fileno()
        self._saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        self._thread = threading.Thread(target=self._loop, name="keys", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        fd = self.stream.fileno()
        while not self._stop.is_set():
            ready, _, _ = select.select([fd], [], [], 0.1)
            if ready:
                self.handle(os.read(fd, 1).decode(errors="ignore"))

    def handle(self, key: str) -> None:
        """Apply one key: space or p toggles pause, q quits."""
        if key in (" ", "p", "P"):
            self.operator.toggle()
        elif key in ("q", "Q"):
            self.operator.quit()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self._saved is not None:
            import termios

            termios.tcsetattr(self.stream.fileno(), termios.TCSADRAIN, self._saved)


class LiveDisplay:
    """A tick observer that redraws at most `fps` times a second."""

    def __init__(self, fps: float = 10.0) -> None:
        self.fps = fps
        self._last = 0.0
        self._live: Live | None = None

    def __enter__(self) -> LiveDisplay:
        self._live = Live(Text("starting…"), auto_refresh=False, transient=False)
        self._live.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        if self._live is not None:
            self._live.__exit__(*exc)

    def __call__(self, ex: Executive) -> None:
        now = time.monotonic()
        if now - self._last < 1.0 / self.fps and ex.status == py_trees.common.Status.RUNNING:
            return
        self._last = now
        if self._live is not None:
            self._live.update(self.render(ex), refresh=True)

    def render(self, ex: Executive) -> Group:
        """The whole screen for the executive's current state."""
        tree = py_trees.display.unicode_tree(ex.tree.root, show_status=True)
        s = ex.sensors
        ctx = ex.context
        info = Table.grid(padding=(0, 2))
        info.add_column(style="bold")
        info.add_column()
        info.add_row("mission", f"{ex.mission.name}  [{ex.status.name}]"
                     + (f"  reason: {ex.outcome.reason}" if ex.outcome.reason else ""))
        info.add_row("time", f"{ctx.clock.now() - ex.start_time:6.1f} s   tick {ex.ticks}")
        info.add_row("operator", ("PAUSED" if ctx.operator.paused else "running")
                     + "   (space/p pause, q quit)")
        info.add_row("node", f"{ex.nav.node}" + (f"  on {ex.nav.edge[0]}→{ex.nav.edge[1]}"
                                                 if ex.nav.edge else ""))
        if s is not None:
            low = s.battery_v < ex.mission.guards.battery_min_v
            info.add_row("battery", Text(f"{s.battery_v:5.2f} V  " + ("LOW" if low else "OK"),
                                         style="bold red" if low else "green"))
            o = s.odometry
            info.add_row("odometry", f"x {o.x:7.1f}  y {o.y:7.1f} mm  φ {o.phi_deg:6.1f}°")
            v = s.velocity
            info.add_row("measured", f"vx {v.vx:6.1f}  vy {v.vy:6.1f} mm/s  ω {v.omega:6.1f}°/s")
            info.add_row("bumper", "HIT" if s.bumper else "-")
        sp = ctx.setpoint
        info.add_row("set-point", f"vx {sp.vx:6.1f}  vy {sp.vy:6.1f} mm/s  ω {sp.omega:6.1f}°/s")
        obs = ex.line
        if obs is not None:
            info.add_row("line", "LOST " + (obs.reason or "") if obs.lost else
                         f"offset {obs.offset_mm:6.1f} mm  heading {obs.heading_deg:5.1f}°"
                         + ("  crossing" if obs.crossing_seen else ""))
        plan = ex.bb.get("plan")
        route = list(plan.route) if plan is not None else []
        robot = ex.path[-1] if ex.path else ((s.odometry.x, s.odometry.y) if s else None)
        sketch = grid_sketch(ex.mission.grid, route, set(route[: route.index(ex.nav.node) + 1])
                             if ex.nav.node in route else set(), robot)
        return Group(Panel(info, title="gridbt"), Panel(sketch, title="route"),
                     Panel(Text.from_ansi(tree), title="tree"))
