"""Mission files: schema, loading, `--set` overrides and one-line validation errors.

A mission names a grid, a start pose, a goal or a round of stops (`stops:`, visited in
the order given or in the order of least total cost), a planner and a robot; later sections
(`control`, `guards`, `sim`, `hardware`, …) are dataclasses owned by the modules that use
them and validated by `gridbt.config.schema`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from gridbt.bt.guard_config import GuardsConfig, ReplanConfig
from gridbt.config import schema
from gridbt.config.yamlfile import is_file, parse_value, read_yaml
from gridbt.control.config import ControlConfig, within
from gridbt.errors import ConfigError
from gridbt.fleet.settings import Vda5050Config
from gridbt.hw.hardware import HardwareConfig, RestConfig
from gridbt.hw.interfaces import MotionLimits
from gridbt.hw.shaping import ROBOTINO4_LIMITS
from gridbt.hw.sim.settings import Obstacle, SimConfig
from gridbt.mission.hints import GRID_KEYS, grid_file_hint
from gridbt.mission.order import MAX_BEST_STOPS
from gridbt.mission.plugins import (
    ActionEntry,
    Behaviours,
    BehavioursConfig,
    PluginSpec,
    resolve,
    resolve_actions,
)
from gridbt.perception.observation import VisionConfig, rows_outside
from gridbt.planning.registry import PLANNERS, planner_named
from gridbt.world.grid import Grid
from gridbt.world.gridfile import grid_from_data

HEADINGS = {"E": 0.0, "N": 90.0, "W": 180.0, "S": 270.0}
ROBOTS = ("sim", "robotino")


def heading_name(deg: float) -> str:
    """'N' for 90°, or the number of degrees when not a compass direction."""
    deg = deg % 360.0
    for name, value in HEADINGS.items():
        if abs(deg - value) < 1e-9:
            return name
    return f"{deg:g}°"


def parse_heading(value: Any, key: str) -> float:
    """N, E, S, W (any case) or degrees counter-clockwise from east, normalised to [0, 360)."""
    if isinstance(value, str) and value.strip().upper() in HEADINGS:
        return HEADINGS[value.strip().upper()]
    if isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value):
        return float(value) % 360.0
    raise ConfigError(key, f"{schema.describe(value)} is not a heading (N, E, S, W or degrees)")


@dataclass(frozen=True)
class Pose2:
    """A node and an optional heading in degrees (world frame): the goal."""

    node: str
    heading: float | None = None


@dataclass(frozen=True)
class StartPose:
    """Where the robot stands at the start: a node and a heading in degrees (world frame).

    `from_marker`: the run starts from where the node marker under the camera says
    (`gridbt.app.start_check.start_from_marker`); node and heading are then where the robot
    is expected (what `gridbt plan` plans from, where the simulator puts it)."""

    node: str
    heading: float
    from_marker: bool = False


def _parse_start(data: Any, key: str) -> StartPose:
    from_marker = False
    if isinstance(data, dict) and "from_marker" in data:
        data = dict(data)
        from_marker = data.pop("from_marker")
        if not isinstance(from_marker, bool):
            raise ConfigError(f"{key}.from_marker",
                              f"expected true or false, got {schema.describe(from_marker)}")
    pose = _parse_pose(data, key, need_heading=True, keys=("node", "heading", "from_marker"))
    assert pose.heading is not None
    return StartPose(pose.node, pose.heading, from_marker)


def _parse_pose(data: Any, key: str, need_heading: bool,
                keys: tuple[str, ...] = ("node", "heading")) -> Pose2:
    if isinstance(data, str):
        data = {"node": data}
    if not isinstance(data, dict):
        raise ConfigError(key, f"expected a mapping like {{node: A, heading: N}}, got "
                          f"{schema.describe(data)}")
    for k in data:
        if k not in ("node", "heading"):
            raise schema.unknown_key(f"{key}.{k}", k, keys)
    if "node" not in data:
        raise ConfigError(f"{key}.node", "missing required key")
    node = data["node"]
    if not isinstance(node, str):
        node = str(node) if isinstance(node, int) and not isinstance(node, bool) else node
    if not isinstance(node, str):
        raise ConfigError(f"{key}.node", f"expected a node name, got {schema.describe(node)}")
    if "heading" in data and data["heading"] is not None:
        heading = parse_heading(data["heading"], f"{key}.heading")
    elif need_heading:
        raise ConfigError(f"{key}.heading", "missing required key (N, E, S, W or degrees)")
    else:
        heading = None
    return Pose2(node, heading)


@dataclass(frozen=True)
class StopEntry:
    """One item of `stops:` as the file gives it."""

    node: str = schema.doc("the node to stop at")
    heading: str | float | None = schema.doc(
        "face this way on arrival (N, E, S, W or degrees); none: as the route arrives", None)
    wait_s: float = schema.doc("stand still this long on arrival (a `wait` action), s", 0.0,
                               ge=0)
    at_node: list[ActionEntry] = schema.doc(
        "actions run in order on arrival (after the wait), like behaviours.at_nodes", [])


@dataclass(frozen=True)
class Stop:
    """A stop of the mission: where, which way to face, and what to do there (resolved)."""

    node: str
    heading: float | None = None
    wait_s: float = 0.0
    actions: tuple[PluginSpec, ...] = ()
    given: int = 0                      # its place in the file's `stops:` list

    @property
    def pose(self) -> Pose2:
        return Pose2(self.node, self.heading)


ORDERS = ("as_given", "best")


@dataclass(frozen=True)
class ExecutiveConfig:
    """Mission section `executive:`: how the tree is ticked."""

    tick_hz: float = schema.doc("tree ticks per second", 20.0, ge=1, le=1000)
    max_time_s: float = schema.doc("give up (FAILURE 'timeout') after this mission time", 600.0,
                                   gt=0, le=86400)


@dataclass(frozen=True)
class Mission:
    """A validated mission: everything the planner, the tree and the adapters need.

    Frozen, and nothing in it changes while it runs (blocked edges, progress and every
    other bit of run state belong to the run), so one Mission can be run again and again.
    """

    name: str
    grid: Grid
    start: StartPose
    goal: Pose2
    planner: str = "dijkstra"
    #: the stops, empty for a mission with only a goal. With stops `goal` is the last of
    #: them. In the order they are visited once `visit_ordered`: loading does not plan, so
    #: `order: best` is resolved when the legs are planned (`mission.legs.plan_mission`,
    #: which gives the run a mission with its stops in visit order).
    stops: tuple[Stop, ...] = ()
    order: str = "as_given"
    ends_at_goal: bool = False          # `goal:` given with `stops:`: the last stop, fixed
    visit_ordered: bool = True          # the stops are in visit order (as given, or resolved)
    robot: str = "sim"
    control: ControlConfig = field(default_factory=ControlConfig)
    guards: GuardsConfig = field(default_factory=GuardsConfig)
    executive: ExecutiveConfig = field(default_factory=ExecutiveConfig)
    hardware: HardwareConfig = field(default_factory=HardwareConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    vision: VisionConfig = field(default_factory=VisionConfig)
    replan: ReplanConfig = field(default_factory=ReplanConfig)
    behaviours: Behaviours = field(default_factory=Behaviours)
    vda5050: Vda5050Config = field(default_factory=Vda5050Config)
    obstacles: list[Obstacle] = field(default_factory=list)
    calibration: Path | None = None
    source: Path | None = None

    @property
    def destinations(self) -> tuple[Stop, ...]:
        """Where the robot goes, in order: the stops, or the goal as the one stop."""
        return self.stops or (Stop(self.goal.node, self.goal.heading),)

    @property
    def base_dir(self) -> Path:
        """Folder that relative paths in the mission are read from."""
        return self.source.parent if self.source else Path.cwd()


#: Sections held as typed dataclasses: key -> class (each one is a field of Mission).
SECTIONS: dict[str, type] = {
    "control": ControlConfig,
    "guards": GuardsConfig,
    "executive": ExecutiveConfig,
    "hardware": HardwareConfig,
    "sim": SimConfig,
    "vision": VisionConfig,
    "replan": ReplanConfig,
    "behaviours": BehavioursConfig,
    "vda5050": Vda5050Config,
}

#: The keys outside the sections: key -> (type, default, doc), for the mission reference.
CORE_KEYS: dict[str, tuple[str, str, str]] = {
    "name": ("text", "the file's name", "the mission's name in messages and plots"),
    "grid": ("path or mapping", "required",
             "a grid file (relative to the mission file) or an inline grid mapping"),
    "start": ("{node, heading, from_marker}", "required",
              "start node and heading: N, E, S, W or degrees counter-clockwise from east; "
              "`from_marker: true`: the run starts from the node and heading the node marker "
              "under the camera gives (refused when none is in view), node and heading are "
              "where the robot is expected"),
    "goal": ("{node, heading}", "required unless `stops`",
             "goal node; with a heading (optional) the route ends with a turn to face it; "
             "with `stops` it is visited after them"),
    "stops": ("list of stops", "[]", "stops visited one after the other (`stops[]` below)"),
    "order": (" \\| ".join(ORDERS), "as_given", "visit the stops in the order given, or in the "
              f"order of least total cost (exact, up to {MAX_BEST_STOPS} stops)"),
    "planner": (" \\| ".join(PLANNERS), "dijkstra", "how the route is planned"),
    "robot": (" \\| ".join(ROBOTS), "sim",
              "the built-in simulator, or the real robot named by `hardware:`"),
    "calibration": ("path", "the lab camera (AXIS 207W, 160x120)",
                    "camera calibration file, relative to the mission file"),
    "obstacles": ("list of obstacles", "[]", "boxes and cylinders on the simulated floor"),
    "class_costs": ("{class: cost}", "{}",
                    "added to the weight of every edge of that class (grid `class:`)"),
    "closed_edges": ("list of [from, to]", "[]",
                     "edges closed for this mission, both ways (`--set closed_edges=[[D,G]]`)"),
}
_CORE = tuple(CORE_KEYS)


def apply_overrides(data: dict, overrides: list[str] | None) -> dict:
    """Apply `KEY=VALUE` overrides (dotted key, YAML-typed value) to mission data."""
    for item in overrides or []:
        if "=" not in item:
            raise ConfigError("--set", f"expected KEY=VALUE, got {item!r}")
        key, text = item.split("=", 1)
        key = key.strip()
        value = parse_value(text, key) if text.strip() else ""
        schema.set_dotted(data, key, value)
    return data


def load_mission(path: str | Path, overrides: list[str] | None = None) -> Mission:
    """Read, override and validate a mission file; raises ConfigError naming file and key."""
    path = Path(path)
    data = read_yaml(path)
    try:
        if not isinstance(data, dict):
            raise ConfigError("", f"a mission must be a mapping at the top level, got "
                              f"{schema.describe(data)}")
        hint = grid_file_hint(data, path)
        if hint is not None:
            raise hint
        data = apply_overrides(data, overrides)
        return mission_from_data(data, path)
    except ConfigError as exc:
        raise exc.with_source(str(path)) from None


def mission_from_data(data: dict, source: Path | None = None) -> Mission:
    """Validate mission data (already overridden); relative paths resolve against `source`."""
    base = source.parent if source else Path.cwd()
    known = _CORE + tuple(SECTIONS)
    for k in data:
        if k not in known:
            if k in GRID_KEYS:
                raise ConfigError(str(k), "a grid key: a mission's grid goes under `grid:` "
                                  "(a grid file's path, or the grid's keys below it)")
            raise schema.unknown_key(str(k), k, known)
    for k in ("grid", "start"):
        if k not in data:
            raise ConfigError(k, "missing required key")
    if "goal" not in data and not data.get("stops"):
        raise ConfigError("goal", "missing required key (or give `stops`)")
    name = data.get("name", source.stem if source else "mission")
    if not isinstance(name, str):
        raise ConfigError("name", f"expected text, got {schema.describe(name)}")
    grid = _load_grid(data["grid"], base)
    grid = grid.with_rules(_class_costs(data.get("class_costs"), grid),
                           _closed_edges(data.get("closed_edges"), grid))
    start = _parse_start(data["start"], "start")
    if start.from_marker and (grid.markers is None or not len(grid.markers)):
        raise ConfigError("start.from_marker", f"grid {grid.name} has no markers to start "
                          "from (`markers:` in the grid file)")
    goal = (_parse_pose(data["goal"], "goal", need_heading=False) if "goal" in data
            else None)
    for key, pose in (("start", start), ("goal", goal)):
        if pose is not None and pose.node not in grid:
            raise ConfigError(
                f"{key}.node",
                f"{pose.node!r} is not a node of grid {grid.name} (nodes: {grid.describe_nodes()})",
            )
    planner = data.get("planner", "dijkstra")
    planner_named(planner, "planner")
    robot = data.get("robot", "sim")
    if robot not in ROBOTS:
        raise ConfigError("robot", f"{schema.describe(robot)} is not one of {', '.join(ROBOTS)}")
    calibration = data.get("calibration")
    if calibration is not None:
        if not isinstance(calibration, str):
            raise ConfigError("calibration", "expected a path to a calibration file")
        written = calibration
        calibration = _resolve(base / calibration, "calibration")
        if not is_file(calibration, "calibration", "a calibration file"):
            raise ConfigError("calibration", f"file not found: {calibration}")
        _check_calibration(calibration, written)
    sections: dict[str, Any] = {k: schema.load(cls, data.get(k), k)
                                for k, cls in SECTIONS.items()}
    sections["control"] = within(sections["control"], robot_limits(
        robot, sections["sim"], sections["hardware"]))
    sections["obstacles"] = schema.convert(list[Obstacle], data.get("obstacles") or [],
                                           "obstacles")
    sections["behaviours"] = _with_grid_actions(resolve(sections["behaviours"], base, grid),
                                                grid, data["grid"], base)
    _check_rows(sections["vision"], calibration)
    stops = _parse_stops(data.get("stops"), grid, base)
    order = data.get("order", "as_given")
    if order not in ORDERS:
        raise ConfigError("order", f"{schema.describe(order)} is not one of {', '.join(ORDERS)}")
    ends_at_goal = bool(stops) and goal is not None
    if stops:
        if goal is not None:
            stops.append(Stop(goal.node, goal.heading, given=len(stops)))
        free = len(stops) - ends_at_goal
        if order == "best" and free > MAX_BEST_STOPS:  # ordered when the legs are planned
            raise ConfigError("order", f"best is exact up to {MAX_BEST_STOPS} stops, not "
                              f"{free}: give them in the order to visit them (order: as_given)")
        goal = stops[-1].pose
    assert goal is not None
    return Mission(name=name, grid=grid, start=start, goal=goal, planner=planner, robot=robot,
                   stops=tuple(stops), order=order, ends_at_goal=ends_at_goal,
                   visit_ordered=order == "as_given" or len(stops) - ends_at_goal < 2,
                   calibration=calibration, source=source, **sections)


def robot_limits(robot: str, sim: SimConfig, hardware: HardwareConfig) -> MotionLimits | None:
    """The ramp and clamp of the robot the mission drives (a Robotino 3/4's daemon, real on
    REST or simulated with `sim.body.robot_shaping`), or None when it obeys as commanded."""
    if robot == "sim":
        return ROBOTINO4_LIMITS if sim.body.robot_shaping == "robotino4" else None
    return hardware.base.limits if isinstance(hardware.base, RestConfig) else None


def _parse_stops(data: Any, grid: Grid, base: Path) -> list[Stop]:
    """`stops:`: each stop's node, heading, wait and actions, checked."""
    entries = schema.convert(list[StopEntry], data or [], "stops")
    out = []
    for i, e in enumerate(entries):
        key = f"stops[{i}]"
        if e.node not in grid:
            raise ConfigError(f"{key}.node", f"{e.node!r} is not a node of grid {grid.name} "
                              f"(nodes: {grid.describe_nodes()})")
        heading = None if e.heading is None else parse_heading(e.heading, f"{key}.heading")
        actions = resolve_actions(e.at_node, base, f"{key}.at_node")
        out.append(Stop(e.node, heading, e.wait_s, actions, given=i))
    return out



def _class_costs(data: Any, grid: Grid) -> dict[str, float]:
    """`class_costs: {door: 5}`: every class must be one some edge of the grid has."""
    costs = schema.convert(dict[str, float], data or {}, "class_costs")
    known = grid.rules.classes() if grid.rules is not None else set()
    for name, cost in costs.items():
        if name not in known:
            have = f"classes: {', '.join(sorted(known))}" if known else "it has no classes"
            raise ConfigError(f"class_costs.{name}", f"no edge of grid {grid.name} has this "
                              f"class ({have})")
        if cost < 0:
            raise ConfigError(f"class_costs.{name}", f"must be at least 0 (got {cost:g})")
    result: dict[str, float] = costs
    return result


def _closed_edges(data: Any, grid: Grid) -> list[tuple[str, str]]:
    """`closed_edges: [[D, G]]`: each pair closes D→G and G→D (the ones that exist)."""
    pairs = schema.convert(list[tuple[str, str]], data or [], "closed_edges")
    out: list[tuple[str, str]] = []
    for i, (a, b) in enumerate(pairs):
        key = f"closed_edges[{i}]"
        for node in (a, b):
            if node not in grid:
                raise ConfigError(key, f"{node!r} is not a node of grid {grid.name} "
                                  f"(nodes: {grid.describe_nodes()})")
        found = [(u, v) for u, v in ((a, b), (b, a)) if grid.edge(u, v) is not None]
        if not found:
            raise ConfigError(key, f"grid {grid.name} has no edge between {a} and {b}")
        out += found
    return out


def _with_grid_actions(behaviours: Behaviours, grid: Grid, written: Any,
                       base: Path) -> Behaviours:
    """The grid file's actions at nodes (`at_nodes:`, e.g. a Nav2 stop operation) run
    before the mission's own at the same node."""
    if not grid.node_actions:
        return behaviours
    where = (Path(grid.source).parent if grid.source else base)
    key = f"grid ({written}) at_nodes" if isinstance(written, str) else "grid.at_nodes"
    entries = schema.convert(dict[str, list[ActionEntry]], grid.node_actions, key)
    from_grid = resolve(BehavioursConfig(at_nodes=entries), where, grid, key=key).at_nodes
    at_nodes = {n: (*from_grid.get(n, ()), *behaviours.at_nodes.get(n, ()))
                for n in {*from_grid, *behaviours.at_nodes}}
    return replace(behaviours, at_nodes=at_nodes)


def _check_rows(vision: VisionConfig, calibration: Path | None) -> None:
    """The look-ahead rows lie inside the image the camera is calibrated for."""
    from gridbt.perception.camera import load_camera_model

    w, h = load_camera_model(calibration).resolution
    outside = rows_outside(vision, w, h)
    if outside:
        raise ConfigError("vision.rows", f"row {outside[0]:g} is outside the {w}x{h} image "
                          f"of the calibration (rows are given at 160x120: 0 to 119)")


def _check_calibration(path: Path, written: str) -> None:
    """A calibration a mission can drive by: well formed and not marked uncalibrated."""
    from gridbt.perception.camera import CameraModel

    model = CameraModel.load(path)
    if not model.placed:
        raise ConfigError("calibration", f"{written} is marked uncalibrated "
                          f"({model.uncalibrated}); fit it again with --origin-mm and "
                          "--rotation-deg measured (docs/calibration.md)")


def _resolve(path: Path, key: str) -> Path:
    """The absolute path; a symlink loop or an unreadable folder is a ConfigError."""
    try:
        return path.resolve()
    except (OSError, RuntimeError) as exc:
        raise ConfigError(key, f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") \
            from None


def _load_grid(value: Any, base: Path) -> Grid:
    if isinstance(value, str):
        path = _resolve(base / value, "grid")
        try:
            data = read_yaml(path)
        except ConfigError as exc:
            raise ConfigError("grid", f"{value}: {exc.message}") from None
        try:
            return grid_from_data(data, str(base / value))
        except ConfigError as exc:
            raise ConfigError(f"grid ({value}) {exc.key}".rstrip(), exc.message) from None
    if isinstance(value, dict):
        try:
            return grid_from_data(value)
        except ConfigError as exc:
            raise exc.under("grid") from None
    raise ConfigError("grid", f"expected a grid file path or a grid mapping, got "
                      f"{schema.describe(value)}")
