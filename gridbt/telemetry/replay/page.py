"""`gridbt replay TRACE -o RUN.html`: one self-contained page to scrub through a run.

Scripts, styles and the run's data are inlined, so the file opens anywhere, offline,
and can be mailed or attached to an issue. The page's own code is `page.js`/`page.css`
beside this module; the data is one JSON object built here from a ReplayRun.
"""

from __future__ import annotations

import html
import json
from importlib import resources
from pathlib import Path
from typing import Any

from gridbt.errors import InputError
from gridbt.telemetry.replay.run import ReplayRun, event_level, event_text

_CHAR = {"INVALID": "-", "RUNNING": "R", "SUCCESS": "S", "FAILURE": "F"}


def _r(v: Any, nd: int = 1) -> Any:
    return None if v is None else round(float(v), nd)


def page_data(run: ReplayRun) -> dict[str, Any]:
    """The JSON object the page reads: map, per-tick state, tree versions, routes, events."""
    ticks = []
    for tick in run.ticks:
        rec = tick.record
        sensors = rec.get("sensors") or {}
        tree = run.trees[tick.tree_version]
        ticks.append({
            "t": rec["t"], "k": rec["tick"], "s": rec.get("status"), "a": rec.get("active"),
            "p": None if tick.pose is None else [_r(tick.pose[0]), _r(tick.pose[1]),
                                                 _r(tick.pose[2])],
            "o": None if tick.odom is None else [_r(v) for v in tick.odom],
            "sp": rec.get("setpoint"), "v": sensors.get("vel"), "b": sensors.get("battery_v"),
            "bu": sensors.get("bumper"), "d": sensors.get("min_distance_m"),
            "l": rec.get("line"), "n": rec.get("node"), "e": rec.get("edge"),
            "tv": tick.tree_version,
            "st": "".join(_CHAR.get(tick.statuses.get(n["id"], "INVALID"), "-") for n in tree),
        })
    return {
        "title": run.title,
        "map": run.map,
        "duration": run.duration_s(),
        "ticks": ticks,
        "trees": [[{"id": n["id"], "name": n["name"], "kind": n["kind"], "depth": n["depth"]}
                   for n in tree] for tree in run.trees],
        "routes": [[i, r, re] for (i, r), re in zip(run.routes, run.replanned, strict=True)],
        "blocked": [[i, b] for i, b in run.blocked],
        "events": [[i, run.ticks[i].record["t"], event_level(e["event"]), event_text(e)]
                   for i, e in run.events],
    }


def _asset(name: str) -> str:
    return resources.files("gridbt.telemetry.replay").joinpath(name).read_text(encoding="utf-8")


def render_page(run: ReplayRun) -> str:
    """The page as one HTML string."""
    data = json.dumps(page_data(run), ensure_ascii=False, separators=(",", ":"))
    # nothing inside the JSON may close the <script> element it lives in
    data = data.replace("</", "<\\/").replace("<!--", "<\\!--")
    out = _asset("page.html")
    for key, value in (("__CSS__", _asset("page.css")), ("__JS__", _asset("page.js")),
                       ("__TITLE__", html.escape(run.title))):
        out = out.replace(key, value)
    return out.replace("__DATA__", data)


def write_page(run: ReplayRun, path: str | Path) -> None:
    """Write the page; an unwritable path is one clear error."""
    try:
        Path(path).write_text(render_page(run), encoding="utf-8")
    except OSError as exc:
        raise InputError(f"-o {path}: cannot write: {exc.strerror or exc}") from None
