"""Live terminal display (rich): robot state, the tree with its statuses, the route on a sketch.

The screen is laid out for the terminal it runs in (80×24 and up): the header (mission,
state, time, last and next node, edge, stops done and left, re-planned, battery,
set-point, line) and the tree's active branch come
first; the rest of the tree folds (finished motions into a count, idle guards into one
line) when rows are short; the route sketch goes beside the tree when the terminal is
wide, below it when there is room, and is left out otherwise. A motion finished before a
pause stays shown as done (py_trees resets the interrupted branch to INVALID).

The operator keys are read by `gridbt.operator.keys.KeyReader` (display or not).
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import py_trees
from py_trees.common import Status
from rich.live import Live
from rich.text import Text

from gridbt.bt.guard_config import battery_limit_v
from gridbt.operator.keys import KeyReader
from gridbt.world.grid import Grid

if TYPE_CHECKING:
    from gridbt.executive.record import TickRecord

__all__ = ["KeyReader", "LiveDisplay", "render_screen", "screen_text", "tree_lines"]

#: Terminal size used when the real one cannot be read.
DEFAULT_SIZE = (80, 24)
#: Narrowest tree column beside the sketch; below this the sketch goes under the tree.
MIN_TREE_WIDTH = 46
#: Sketch cell sizes (columns, rows per grid step), largest first.
CELLS = ((6, 2), (4, 2), (3, 1), (2, 1))

_MARK = {Status.SUCCESS: ("✓", "green"), Status.FAILURE: ("✕", "red"),
         Status.RUNNING: ("▶", "bold yellow"), Status.INVALID: ("·", "dim")}
_INTERRUPTED = ("‖", "magenta")
_LAYOUT_NAME = re.compile(r"^r(\d+)c(\d+)$")


# ----- the route sketch ---------------------------------------------------------------------
def _axis(values: np.ndarray) -> tuple[np.ndarray, bool]:
    """Distinct coordinates (1 mm) and whether nodes sit on a lattice of them (few values)."""
    u = np.unique(np.round(values, 0))
    return u, len(u) <= 40


def _labels(grid: Grid) -> tuple[list[str], list[str]]:
    """Column and row labels: c0/r0 for r{row}c{col} names, else the position in metres."""
    xs, _ = _axis(grid.xy[:, 0])
    ys, _ = _axis(grid.xy[:, 1])
    if grid.names and all(_LAYOUT_NAME.match(n) for n in grid.names):
        return [f"c{j}" for j in range(len(xs))], [f"r{i}" for i in range(len(ys))]
    return [f"{x / 1000:g}" for x in xs], [f"{y / 1000:g}" for y in ys]


def sketch_size(grid: Grid, cell: tuple[int, int]) -> tuple[int, int]:
    """Width and height (characters) of the sketch at one cell size."""
    xs, _ = _axis(grid.xy[:, 0])
    ys, _ = _axis(grid.xy[:, 1])
    cols, rows = _labels(grid)
    gutter = max(len(r) for r in rows) + 1
    width = gutter + (len(xs) - 1) * cell[0] + max(1, len(cols[-1]))
    return width, (len(ys) - 1) * cell[1] + 2


def fit_cell(grid: Grid, width: int, height: int) -> tuple[int, int] | None:
    """The largest cell size whose sketch fits width×height, or None."""
    for cell in CELLS:
        w, h = sketch_size(grid, cell)
        if w <= width and h <= height:
            return cell
    return None


def grid_sketch(grid: Grid, route: list[str], done_nodes: set[str],
                robot_xy: tuple[float, float] | None,
                cell: tuple[int, int] = (6, 2)) -> Text:
    """The grid as text: nodes, edges, the route highlighted, the robot as ●, rows and columns.

    Node names are written when they fit the cell (A…I on the lab grid); otherwise each
    node is a dot and the row labels (left) and column labels (bottom) tell them apart:
    `r3`/`c7` for r{row}c{col} grids, positions in metres for others.
    """
    xs, lattice_x = _axis(grid.xy[:, 0])
    ys, lattice_y = _axis(grid.xy[:, 1])
    if not (lattice_x and lattice_y):
        return Text(f"grid {grid.name}: {len(grid)} nodes (not a lattice; no sketch)")
    col_labels, row_labels = _labels(grid)
    gutter = max(len(r) for r in row_labels) + 1
    cw, ch = cell
    width, height = sketch_size(grid, cell)
    rows = height - 1
    canvas = [[" "] * width for _ in range(rows)]
    style = [[""] * width for _ in range(rows)]

    def at(x: float, y: float) -> tuple[int, int]:
        cx = float(np.interp(x, xs, np.arange(len(xs)))) if len(xs) > 1 else 0.0
        cy = float(np.interp(y, ys, np.arange(len(ys)))) if len(ys) > 1 else 0.0
        return gutter + int(round(cx * cw)), rows - 1 - int(round(cy * ch))

    route_edges = set(zip(route, route[1:]))
    closed = set(grid.closed)
    for e in grid.edges():
        (c1, r1), (c2, r2) = at(*grid.position(e.src)), at(*grid.position(e.dst))
        on_route = (e.src, e.dst) in route_edges or (e.dst, e.src) in route_edges
        blocked = ((grid.is_blocked(e.src, e.dst) or (e.src, e.dst) in closed)
                   and (grid.is_blocked(e.dst, e.src) or (e.dst, e.src) in closed))
        mark = "bold red" if on_route else ("dim red" if blocked else "dim")
        if r1 == r2:
            for c in range(min(c1, c2) + 1, max(c1, c2)):
                if not (style[r1][c] == "bold red"):
                    canvas[r1][c], style[r1][c] = ("╌" if blocked else "─"), mark
        elif c1 == c2:
            for r in range(min(r1, r2) + 1, max(r1, r2)):
                if not (style[r][c1] == "bold red"):
                    canvas[r][c1], style[r][c1] = ("╎" if blocked else "│"), mark
    layout_names = all(_LAYOUT_NAME.match(n) for n in grid.names)
    names_fit = not layout_names and all(len(n) < cw or len(n) == 1 for n in grid.names)
    route_nodes = set(route)
    for name in grid.names:
        c, r = at(*grid.position(name))
        label = name if names_fit else "o"
        look = ("bold green" if name in done_nodes else
                "bold yellow" if name in route_nodes else "")
        for k, chr_ in enumerate(label):
            if c + k < width:
                canvas[r][c + k], style[r][c + k] = chr_, look
    for i, lab in enumerate(row_labels):
        r = rows - 1 - i * ch
        for k, chr_ in enumerate(lab.rjust(gutter - 1)):
            canvas[r][k], style[r][k] = chr_, "cyan"
    if robot_xy is not None and all(np.isfinite(robot_xy)):
        c, r = at(*robot_xy)
        near = float(np.min(np.hypot(*(grid.xy - np.asarray(robot_xy)).T)))
        if near > 100.0 and canvas[r][c] not in ("─", "│", "╌", "╎", " "):
            # off the node by more than 10 cm: show it on the edge beside the node
            fx = float(np.interp(robot_xy[0], xs, np.arange(len(xs)))) * cw + gutter - c
            fy = rows - 1 - float(np.interp(robot_xy[1], ys, np.arange(len(ys)))) * ch - r
            if abs(fx) >= abs(fy):
                c += 1 if fx > 0 else -1
            else:
                r += 1 if fy > 0 else -1
        if 0 <= r < rows and gutter <= c < width:
            if canvas[r][c] in ("─", "│", "╌", "╎", " "):
                canvas[r][c], style[r][c] = "●", "bold cyan"
            else:  # on a node: keep its name, shown in reverse
                style[r][c] = "bold reverse cyan"
    text = Text()
    for r in range(rows):
        for c in range(width):
            text.append(canvas[r][c], style=style[r][c] or None)
        text.append("\n")
    footer = [" "] * width
    step = 1
    while step < len(col_labels) and max(len(s) for s in col_labels) >= step * cw:
        step += 1
    for j in range(0, len(col_labels), step):
        c = gutter + j * cw
        for k, chr_ in enumerate(col_labels[j]):
            if c + k < width:
                footer[c + k] = chr_
    text.append("".join(footer).rstrip(), style="cyan")
    return text


# ----- the tree ---------------------------------------------------------------------------
@dataclass
class _Row:
    """One line of the tree: depth, mark, name, note; `keep` rows are on the active branch."""

    depth: int
    mark: tuple[str, str]
    name: str
    note: str = ""
    keep: bool = False


class StatusMemory:
    """The last status each behaviour had other than INVALID (py_trees resets interrupted ones).

    So a motion finished before a pause still shows as done, and the one that was running
    shows as interrupted, while the Pause branch holds the robot still.
    """

    def __init__(self) -> None:
        self._last: dict[Any, Status] = {}

    def update(self, root: py_trees.behaviour.Behaviour) -> None:
        """Remember the statuses after a tick."""
        for node in root.iterate():
            if node.status != Status.INVALID:
                self._last[node.id] = node.status

    @staticmethod
    def _resumable(node: py_trees.behaviour.Behaviour) -> bool:
        """A child of a Sequence with memory: what it finished stays finished on resume."""
        parent = node.parent
        return isinstance(parent, py_trees.composites.Sequence) and bool(parent.memory)

    def interrupted(self, node: py_trees.behaviour.Behaviour) -> bool:
        """A motion that was running when its branch was interrupted; it resumes there."""
        return (node.status == Status.INVALID and not getattr(node, "children", None)
                and self._last.get(node.id) == Status.RUNNING and self._resumable(node))

    def done(self, node: py_trees.behaviour.Behaviour) -> bool:
        """Finished: SUCCESS now, or before its branch was interrupted."""
        return node.status == Status.SUCCESS or (
            node.status == Status.INVALID and self._last.get(node.id) == Status.SUCCESS
            and self._resumable(node))

    def mark(self, node: py_trees.behaviour.Behaviour) -> tuple[str, str]:
        """The status mark: py_trees' status, or done / interrupted from memory."""
        if node.status != Status.INVALID:
            return _MARK[node.status]
        if self.done(node):
            return ("✓", "dim green")
        if any(self.interrupted(b) for b in node.iterate()):
            return _INTERRUPTED
        return _MARK[Status.INVALID]


def _kind(node: py_trees.behaviour.Behaviour) -> str:
    """'Sequence, memory' for a composite (by its py_trees kind, also for a subclass such as
    the Route), '' for a leaf."""
    if isinstance(node, py_trees.composites.Composite):
        memory = getattr(node, "memory", None)
        kind = next((k for k in ("Selector", "Sequence", "Parallel")
                     if isinstance(node, getattr(py_trees.composites, k))), type(node).__name__)
        return f"{kind}, memory" if memory else (f"{kind}, no memory" if memory is not None
                                                  else kind)
    return ""


def tree_rows(root: py_trees.behaviour.Behaviour, memory: StatusMemory, level: int,
              notes: dict[Any, str] | None = None) -> list[_Row]:
    """The tree as rows at a level of detail (0 = everything … 4 = the active branch only).

    1 folds composites off the active branch to one line; 2 also folds the finished
    motions before the running one into a count and the pending ones after the next into
    "more"; 3 also joins runs of folded siblings into one line; 4 keeps only the branch.
    """
    notes = notes or {}
    tip = root.tip() if root.status == Status.RUNNING else None
    path = set()
    # the active branch, and the branch a pause interrupted (it resumes there)
    for start in [tip] + [b for b in root.iterate() if memory.interrupted(b)]:
        node = start
        while node is not None:
            path.add(node.id)
            node = node.parent
    rows: list[_Row] = []

    def add(node: py_trees.behaviour.Behaviour, depth: int) -> None:
        on_path = node.id in path
        kids = list(getattr(node, "children", []) or [])
        note = notes.get(node.id, "")
        if not note and node is tip and node.feedback_message:
            note = node.feedback_message
        if kids and level >= 1 and not on_path and node is not root:
            rows.append(_Row(depth, memory.mark(node), node.name, note))
            return
        label = node.name + (f" ({_kind(node)})" if kids and level == 0 else "")
        rows.append(_Row(depth, memory.mark(node), label, note, keep=on_path or node is root))
        if not kids:
            return
        running_child = next((i for i, k in enumerate(kids) if k.id in path
                              and (k.status == Status.RUNNING or memory.interrupted(k)
                                   or k.status == Status.INVALID)), None)
        if level >= 2 and running_child is not None and isinstance(
                node, py_trees.composites.Sequence):
            before = [k for k in kids[:running_child] if memory.done(k)]
            rest = kids[:running_child]
            if len(before) == len(rest) and len(rest) > 1:
                rows.append(_Row(depth + 1, ("✓", "green"), f"{len(rest) - 1} done", ""))
                kids_shown = [rest[-1]] + kids[running_child:running_child + 2]
                more = kids[running_child + 2:]
            else:
                kids_shown = kids[:running_child + 2]
                more = kids[running_child + 2:]
            for k in kids_shown:
                add(k, depth + 1)
            if more:
                rows.append(_Row(depth + 1, _MARK[Status.INVALID],
                                 f"{len(more)} more: " + ", ".join(k.name for k in more), ""))
            return
        for k in kids:
            add(k, depth + 1)

    add(root, 0)
    if level >= 3:
        rows = _join_folded(rows)
    if level >= 4:
        rows = [r for r in rows if r.keep] or rows[:1]
    return rows


def _join_folded(rows: list[_Row]) -> list[_Row]:
    """Runs of two or more folded rows at one depth become one row."""
    out: list[_Row] = []
    run: list[_Row] = []

    def flush() -> None:
        if len(run) > 1:
            names = ", ".join(f"{r.name} {r.mark[0]}" for r in run)
            out.append(_Row(run[0].depth, ("", ""), names))
        else:
            out.extend(run)
        run.clear()

    for r in rows:
        if not r.keep and (not run or run[0].depth == r.depth):
            run.append(r)
            continue
        flush()
        if not r.keep:
            run.append(r)
        else:
            out.append(r)
    flush()
    return out


def render_rows(rows: list[_Row], width: int) -> list[Text]:
    """Rows as text lines of at most `width` cells (two spaces of indent per depth)."""
    lines = []
    for r in rows:
        t = Text("  " * r.depth)
        if r.mark[0]:
            t.append(r.mark[0] + " ", style=r.mark[1])
        t.append(r.name, style="bold" if r.keep and r.mark[0] == "▶" else None)
        if r.note:
            t.append(f"  {r.note}", style="dim")
        t.truncate(width, overflow="ellipsis")
        lines.append(t)
    return lines


def tree_lines(root: py_trees.behaviour.Behaviour, memory: StatusMemory, width: int,
               height: int, notes: dict[Any, str] | None = None) -> list[Text]:
    """The most detailed tree rendering that fits width×height (the active branch kept)."""
    rows: list[_Row] = []
    for level in range(5):
        rows = tree_rows(root, memory, level, notes)
        if len(rows) <= height:
            return render_rows(rows, width)
    keep = [i for i, r in enumerate(rows) if r.keep]
    end = (keep[-1] + 1) if keep else height
    return render_rows(rows[max(0, end - height):end], width)


# ----- the header ---------------------------------------------------------------------------
def _fields(rec: TickRecord) -> list[Text]:
    """Header fields, most important first: they are packed into lines by width."""
    s, mission = rec.sensors, rec.mission
    state = "PAUSED" if rec.paused and rec.status == Status.RUNNING else rec.status.name
    colour = {"SUCCESS": "bold green", "FAILURE": "bold red", "PAUSED": "bold magenta"}.get(
        state, "bold yellow")
    head = Text(mission.name, style="bold")
    head.append("  ")
    head.append(state, style=colour)
    if rec.reason:
        head.append(f" ({rec.reason})", style="red")
    fields = [head, Text(f"t {rec.t:.1f} s")]
    prog = rec.progress
    where = Text(f"last node {prog.last_node}  next {prog.next_node or '-'}")
    if prog.edge:
        where.append(f"  edge {prog.edge[0]}→{prog.edge[1]}")
    fields.append(where)
    if mission.stops:
        fields.append(Text(f"stops {prog.stops_done} done, {prog.stops_left} left"
                           + (f" (to {prog.stop})" if prog.stops_left else "")))
    if prog.replanned:
        fields.append(Text("re-planned", style="bold yellow"))
    if s is not None:
        low = s.battery_v < battery_limit_v(mission.guards, s.extra.get("battery_type"))
        fields.append(Text(f"battery {s.battery_v:.2f} V " + ("LOW" if low else "OK"),
                           style="bold red" if low else "green"))
    sp = rec.setpoint
    fields.append(Text(f"set-point vx {sp.vx:.0f} vy {sp.vy:.0f} mm/s ω {sp.omega:.1f}°/s"))
    obs = rec.line
    if obs is not None:
        if obs.lost:
            fields.append(Text("line LOST" + (f" {obs.reason}" if obs.reason else ""),
                               style="bold red"))
        else:
            fields.append(Text(f"line {obs.offset_mm:+.1f} mm {obs.heading_deg:+.1f}°"
                               + (" crossing" if obs.crossing_seen else "")))
    else:
        fields.append(Text("line -", style="dim"))
    if s is not None:
        v, o = s.velocity, s.odometry
        fields.append(Text(f"measured vx {v.vx:.0f} vy {v.vy:.0f} ω {v.omega:.1f}°/s"))
        fields.append(Text(f"odometry {o.x:.0f}, {o.y:.0f} mm {o.phi_deg:.1f}°"))
        if s.bumper:
            fields.append(Text("BUMPER", style="bold red"))
    fields.append(Text(f"tick {rec.tick}", style="dim"))
    fields.append(Text("space/p pause  q quit", style="dim"))
    return fields


#: The header fields that must be shown (the rest go when lines are short).
_ESSENTIAL = 6


def pack(fields: list[Text], width: int, max_lines: int) -> list[Text]:
    """Fields into lines of `width` cells, two spaces apart, in order; optional ones dropped.

    The first _ESSENTIAL fields are always packed (a too-long one is cut); later ones only
    while they fit in `max_lines`.
    """
    lines: list[Text] = [Text()]
    for i, f in enumerate(fields):
        cur = lines[-1]
        gap = 2 if cur.cell_len else 0
        if cur.cell_len + gap + f.cell_len <= width:
            if gap:
                cur.append("  ")
            cur.append_text(f)
            continue
        if i >= _ESSENTIAL and len(lines) >= max_lines:
            continue
        f = f.copy()
        f.truncate(width, overflow="ellipsis")
        lines.append(f)
    return [ln for ln in lines if ln.cell_len]


# ----- the screen -------------------------------------------------------------------------
def render_screen(rec: TickRecord, width: int, height: int,
                  memory: StatusMemory | None = None) -> Text:
    """The whole screen for a tick's record, at most width×height cells."""
    width, height = max(20, width), max(6, height)
    if memory is None:
        memory = StatusMemory()
        memory.update(rec.tree)
    header = pack(_fields(rec), width, 3 if height < 30 else 5)
    route = list(rec.route)
    node = rec.node
    done = set(route[: route.index(node) + 1]) if node in route else set()
    robot = rec.position
    routes, legs = rec.routes, rec.route_legs
    notes = {}
    plans = [b for b in rec.tree.iterate() if b.name.startswith("Plan route")]
    for i, b in enumerate(plans):   # one per leg, in leg order
        mine = [r for r, leg in zip(routes, legs, strict=False) if leg == i]
        if mine or (i == 0 and route):
            last = mine[-1] if mine else route
            replans = max(0, len(mine) - 1)
            notes[b.id] = (f"re-planned {replans}×: " if replans else "") + " ".join(last)
    grid = rec.mission.grid.with_blocked(list(rec.blocked))
    rule = Text("─" * width, style="dim")
    body_h = height - len(header) - 1
    side_cell = None
    for cell in CELLS:
        w, h = sketch_size(grid, cell)
        if w + 2 + MIN_TREE_WIDTH <= width and h <= body_h:
            side_cell = cell
            break
    lines: list[Text] = [*header, rule]
    if side_cell is not None:
        sw, _ = sketch_size(grid, side_cell)
        tree_w = width - sw - 3
        left = tree_lines(rec.tree, memory, tree_w, body_h, notes)
        right = grid_sketch(grid, route, done, robot, side_cell).split("\n")
        col = max((t.cell_len for t in left), default=0)
        for i in range(max(len(left), len(right))):
            t = left[i].copy() if i < len(left) else Text()
            t.pad_right(col - t.cell_len)
            t.append("   ")
            if i < len(right):
                t.append_text(right[i])
            lines.append(t)
        return Text("\n").join(lines[:height])
    tree = tree_lines(rec.tree, memory, width, body_h, notes)
    lines.extend(tree)
    spare = height - len(lines) - 1
    below = fit_cell(grid, width, spare) if spare > 2 else None
    if below is not None:
        lines.append(rule)
        lines.extend(grid_sketch(grid, route, done, robot, below).split("\n"))
    return Text("\n").join(lines[:height])


def screen_text(rec: TickRecord, width: int, height: int,
                memory: StatusMemory | None = None) -> str:
    """The screen as plain text, lines right-stripped (tests and golden files)."""
    plain = render_screen(rec, width, height, memory).plain
    return "\n".join(line.rstrip() for line in plain.split("\n"))


class LiveDisplay:
    """A tick observer that redraws at most `fps` times a second, sized to the terminal."""

    def __init__(self, fps: float = 10.0, size: tuple[int, int] | None = None) -> None:
        self.fps = fps
        self.size = size
        self.memory = StatusMemory()
        self._last = 0.0
        self._live: Live | None = None

    def __enter__(self) -> LiveDisplay:
        self._live = Live(Text("starting…"), auto_refresh=False, transient=False,
                          vertical_overflow="crop")
        self._live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._live is not None:
            self._live.__exit__(*exc)  # type: ignore[arg-type]

    def terminal_size(self) -> tuple[int, int]:
        """(columns, rows) of the terminal now (it may have been resized)."""
        if self.size is not None:
            return self.size
        if self._live is not None:
            w, h = self._live.console.size
            return int(w), int(h)
        return DEFAULT_SIZE

    def __call__(self, rec: TickRecord) -> None:
        self.memory.update(rec.tree)
        now = time.monotonic()
        if now - self._last < 1.0 / self.fps and rec.status == Status.RUNNING:
            return
        self._last = now
        if self._live is not None:
            self._live.update(self.render(rec), refresh=True)

    def render(self, rec: TickRecord) -> Text:
        """The whole screen for a tick's record, sized to the terminal."""
        w, h = self.terminal_size()
        return render_screen(rec, w, h - 1, self.memory)  # the last row keeps the cursor
