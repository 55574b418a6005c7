"""The fault matrix: every way a mission can end, run through `gridbt run --json --trace`.

Each row asserts the reason and the exit code, a zero set-point as the last thing the
simulator was told (the hardware rows in tests/hil/test_fault_matrix_hil.py look at the
wire), a summary that says what the trace's end record says, and a complete trace: one
record per tick, numbered 1…n, RUNNING until the last, which is the end. The README's
"What ends a mission" table lists the same rows.
"""

from __future__ import annotations

import io
import json
import os
import re
import signal
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import py_trees
import pytest
from rich.console import Console
from rich.live import Live
from rich.text import Text

from gridbt.app import compose
from gridbt.bt.skills.follow_line import FollowLine
from gridbt.cli import main as cli
from gridbt.errors import BaseError
from gridbt.executive.loop import Executive, OperatorScript
from gridbt.executive.record import TickRecord
from gridbt.hw.interfaces import Velocity
from gridbt.hw.sim.simulator import SimBase, SimClock, Simulator
from gridbt.operator import display
from gridbt.telemetry.trace import TreeTrace
from tests.conftest import mission_path

LAB = mission_path("lab_a_to_i")
#: the lab route with a final turn at I to face south: Turn right at I runs 24.4 - 27.4 s
AT_GOAL = ("goal={node: I, heading: S}",)
Inject = Callable[[pytest.MonkeyPatch], list[Any]]  # patches; returns observers to add


def after(t_s: float, action: Callable[[TickRecord], None]) -> Callable[[TickRecord], None]:
    """An observer that acts once, at the first tick at or after mission time t_s."""
    done: list[bool] = []

    def observer(rec: TickRecord) -> None:
        if not done and rec.t >= t_s:
            done.append(True)
            action(rec)

    return observer


def send(*signums: int) -> Callable[[TickRecord], None]:
    """Signal this process (the run's handlers catch it, in this thread)."""

    def action(rec: TickRecord) -> None:
        for signum in signums:
            handler = signal.getsignal(signum)
            assert callable(handler) and getattr(handler, "__module__", "") \
                == "gridbt.app.runner", \
                "the run's signal handlers are not installed"
            os.kill(os.getpid(), signum)

    return action


def raise_after(t_s: float, exc: BaseException) -> Callable[..., None]:
    def check(clock_now: float) -> None:
        if clock_now > t_s:
            raise exc
    return check


def behaviour_raises(mp: pytest.MonkeyPatch) -> list[Any]:
    original = FollowLine.step

    def broken(self: FollowLine) -> Any:
        raise_after(2.0, ZeroDivisionError("controller blew up"))(self.context.clock.now())
        return original(self)

    mp.setattr(FollowLine, "step", broken)
    return []


def probe_raises(mp: pytest.MonkeyPatch) -> list[Any]:
    original = Simulator.true_pose

    def broken(self: Simulator) -> Any:
        raise_after(2.0, RuntimeError("probe lost"))(self.clock.now())
        return original(self)

    mp.setattr(Simulator, "true_pose", broken)
    return []


def base_read_raises(mp: pytest.MonkeyPatch) -> list[Any]:
    original = SimBase.read

    def broken(self: SimBase) -> Any:
        raise_after(2.0, BaseError("I/O board on /dev/ttyX: not responding for 500 ms"))(
            self._sim.clock.now())
        return original(self)

    mp.setattr(SimBase, "read", broken)
    return []


def display_raises(mp: pytest.MonkeyPatch) -> list[Any]:
    """The live display (a real LiveDisplay drawing to a string) fails while drawing."""
    original = display.render_screen

    def broken(rec: TickRecord, *a: Any, **kw: Any) -> Any:
        raise_after(2.0, ValueError("terminal went away"))(rec.t)
        return original(rec, *a, **kw)

    mp.setattr(display, "render_screen", broken)
    live = display.LiveDisplay(fps=1000, size=(100, 30))
    live._live = Live(Text(""), console=Console(file=io.StringIO(), width=100),
                      auto_refresh=False)
    return [live]


def record_raises(mp: pytest.MonkeyPatch) -> list[Any]:
    original = TreeTrace.keys
    seen: list[float] = []   # the mission time of each tick so far

    def broken(self: TreeTrace, root: Any) -> Any:
        if seen and seen[-1] > 2.0:
            raise KeyError("tree walk")
        return original(self, root)

    mp.setattr(TreeTrace, "keys", broken)
    return [lambda rec: seen.append(rec.t)]


def clock_raises(mp: pytest.MonkeyPatch) -> list[Any]:
    """The clock fails between ticks (outside every tick's own handling)."""
    original = SimClock.sleep_until

    def broken(self: SimClock, t: float) -> None:
        raise_after(2.0, OSError("clock source gone"))(self.now())
        original(self, t)

    mp.setattr(SimClock, "sleep_until", broken)
    return []


def observers(*obs: Any) -> Inject:
    return lambda mp: list(obs)


@dataclass
class Fault:
    """One row: what goes wrong, and what the run must give."""

    name: str
    reason: str                        # a regular expression for the summary's reason
    sets: tuple[str, ...] = ()
    mission: str = LAB
    code: int = 1
    inject: Inject | None = None
    trace: str | None = None           # a trace path other than a file in tmp_path
    marks: tuple[Any, ...] = field(default_factory=tuple)


BOX_ON_AD = "{shape: box, center_mm: [0, 600], size_mm: [500, 1200], appear_s: 1.0}"
BOX_AT_I = "{shape: box, center_mm: [2000, 2000], size_mm: [700, 700], appear_s: 11.2}"
FAULTS = [
    Fault("bumper (collision)", "collision", (f"sim.obstacles=[{BOX_ON_AD}]",)),
    Fault("battery low", "battery low", ("sim.battery.drop_at_s=5", "sim.battery.drop_to_v=21")),
    Fault("battery just below the limit, noisy", "battery low",
          ("sim.battery.full_v=22.4", "sim.battery.noise_v=0.1")),
    Fault("battery low during the final turn at the goal", "battery low",
          (*AT_GOAL, "sim.battery.drop_at_s=9.5")),
    Fault("start = goal with a heading, battery low from the start", "battery low",
          ("goal={node: A, heading: S}", "sim.battery.full_v=21",
           "guards.battery_debounce_s=0.3")),
    Fault("collision during the final turn at the goal", "collision",
          (*AT_GOAL, f"sim.obstacles=[{BOX_AT_I}]"), marks=(pytest.mark.slow,)),
    Fault("quit during the final turn at the goal", "quit", AT_GOAL,
          inject=observers(OperatorScript([(11.2, "quit")])), marks=(pytest.mark.slow,)),
    Fault("covered camera", "line lost", ("sim.faults.camera_covered=[[4, 100]]",)),
    Fault("lost line (tape missing)", "line lost",
          ("sim.faults.tape_gaps=[{edge: [A, D], from_mm: 300, to_mm: 1000}, "
           "{edge: [D, G], from_mm: 0, to_mm: 1000}]",)),
    Fault("obstacle, way round it", "", mission=mission_path("lab_obstacle_dg"), code=0,
          marks=(pytest.mark.slow,)),
    Fault("obstacle, no way round", "no route", mission=mission_path("lab_boxed_in")),
    Fault("no route", "no route", ("grid={nodes: {A: [0,0], D: [0,1000], I: [2000, 2000]}, "
                                   "edges: [[A, D, 1]]}",)),
    Fault("arrival unsure (tilted camera)", "arrival unsure",
          ("goal.node=D", "sim.camera.pitch_error_deg=-8")),
    Fault("timeout", "timeout", ("executive.max_time_s=3",)),
    Fault("operator quit", "quit", inject=observers(OperatorScript([(2.0, "quit")]))),
    Fault("operator quit while paused", "quit",
          inject=observers(OperatorScript([(2.0, "pause"), (4.0, "quit")]))),
    Fault("SIGTERM", "terminated", inject=observers(after(2.0, send(signal.SIGTERM)))),
    Fault("SIGHUP", "terminated", inject=observers(after(2.0, send(signal.SIGHUP)))),
    Fault("SIGINT", "quit", inject=observers(after(2.0, send(signal.SIGINT)))),
    Fault("SIGINT twice", "quit",
          inject=observers(after(2.0, send(signal.SIGINT, signal.SIGINT)))),
    Fault("SIGINT three times (breaks a blocking call)", "quit",
          inject=observers(after(2.0, send(signal.SIGINT, signal.SIGINT, signal.SIGINT)))),
    Fault("SIGTERM twice", "terminated",
          inject=observers(after(2.0, send(signal.SIGTERM, signal.SIGTERM)))),
    Fault("exception in a behaviour", r"error: ZeroDivisionError: controller blew up",
          inject=behaviour_raises),
    Fault("exception in the ground-truth probe", r"error: ground truth: RuntimeError: probe lost",
          inject=probe_raises),
    Fault("exception reading the base", r"I/O board on /dev/ttyX: not responding",
          inject=base_read_raises),
    Fault("exception in the live display", r"error: observer LiveDisplay: ValueError: terminal "
          r"went away", inject=display_raises),
    Fault("exception building the trace record", r"error: trace record: KeyError",
          inject=record_raises),
    Fault("exception in the clock between ticks", r"error: OSError: clock source gone",
          inject=clock_raises),
    Fault("trace write fails (disk full)", "trace write failed", trace="/dev/full"),
]


@pytest.fixture
def sims(monkeypatch: pytest.MonkeyPatch) -> list[Simulator]:
    """The simulators the runs open (to ask what they were told last)."""
    made: list[Simulator] = []
    real = compose.make_simulator

    def make(mission: Any, realtime: bool = False) -> Simulator:
        made.append(real(mission, realtime=realtime))
        return made[-1]

    monkeypatch.setattr(compose, "make_simulator", make)
    return made


def add_observers(mp: pytest.MonkeyPatch, extra: list[Any]) -> None:
    setup = Executive.setup

    def with_extra(self: Executive) -> None:
        setup(self)
        for obs in extra:       # a script commands this run's operator
            if isinstance(obs, OperatorScript) and obs.operator is None:
                obs.operator = self.context.operator
        self.observers.extend(extra)

    mp.setattr(Executive, "setup", with_extra)


def run_fault(fault: Fault, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
              capsys: pytest.CaptureFixture[str]) -> tuple[int, dict[str, Any], list[dict], str]:
    py_trees.blackboard.Blackboard.clear()
    extra = fault.inject(monkeypatch) if fault.inject is not None else []
    seen: list[tuple[int, str, str | None]] = []  # what a recorder (MCAP) is shown

    def recorder(rec: TickRecord) -> None:
        seen.append((rec.trace["tick"], rec.trace["status"], rec.trace.get("reason")))

    add_observers(monkeypatch, [recorder, *extra])
    trace = fault.trace or str(tmp_path / "trace.jsonl")
    sets = [a for s in fault.sets for a in ("--set", s)]
    code = cli.main(["run", fault.mission, "--json", "--trace", trace, *sets])
    out = capsys.readouterr()
    summary = json.loads(out.out)
    records = [] if fault.trace else [json.loads(x) for x in Path(trace).read_text().splitlines()]
    # the observers saw every tick once, the end record last
    assert [t for t, _, _ in seen] == list(range(1, summary["ticks"] + 1))
    assert seen[-1][1:] == (summary["status"], summary["reason"])
    return code, summary, records, out.err


@pytest.mark.parametrize("fault", [pytest.param(f, id=f.name, marks=f.marks) for f in FAULTS])
def test_fault_ends_named_stopped_and_traced(fault: Fault, tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str],
                                             sims: list[Simulator]) -> None:
    code, summary, records, err = run_fault(fault, tmp_path, monkeypatch, capsys)
    assert code == fault.code, err
    ok = fault.code == 0
    assert summary["status"] == ("SUCCESS" if ok else "FAILURE")
    if ok:
        assert summary["reason"] is None
    else:
        assert summary["reason"] and re.match(fault.reason, summary["reason"]), summary["reason"]
    assert "Traceback" not in err and "internal error" not in err
    # the simulator's last set-point is zero
    assert len(sims) == 1 and sims[0].commanded == Velocity(0.0, 0.0, 0.0)
    if fault.trace:  # nothing could be written: the summary still names why, after the stop
        return
    # a complete trace: a record per tick, numbered in order, RUNNING until the end record
    assert [r["tick"] for r in records] == list(range(1, summary["ticks"] + 1))
    end = records[-1]
    assert all(r["status"] == "RUNNING" for r in records[:-1])
    assert end["status"] == summary["status"] and end.get("reason") == summary["reason"]
    assert end["setpoint"] == [0.0, 0.0, 0.0]
    assert end["t"] == summary["time_s"]
    if "during the final turn" in fault.name:  # the row's times hold for today's motion
        assert (records[-2]["active"] or "").startswith("Turn right at I"), records[-2]


def test_the_stop_comes_before_the_end_record_and_every_running_skill_is_terminated(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        sims: list[Simulator]) -> None:
    """A SIGTERM mid-edge: the tree is stopped (FollowLine's terminate runs, once, with
    INVALID) and the base told zero before the end record is written."""
    seen: list[tuple[str, bool]] = []
    original = FollowLine.terminate

    def terminate(self: FollowLine, new_status: py_trees.common.Status) -> None:
        if self.status == py_trees.common.Status.RUNNING:
            seen.append((new_status.name, sims[0].commanded == Velocity()))
        original(self, new_status)

    monkeypatch.setattr(FollowLine, "terminate", terminate)
    fault = Fault("SIGTERM", "terminated", inject=observers(after(2.0, send(signal.SIGTERM))))
    code, summary, records, _ = run_fault(fault, tmp_path, monkeypatch, capsys)
    assert code == 1 and summary["reason"] == "terminated"
    assert seen == [("INVALID", False)]  # stopped while still moving: the zero comes next
    changes = records[-1]["changes"]
    assert set(changes.values()) == {"INVALID"}  # the end record shows the stopped tree
    events = [e["event"] for e in records[-1].get("events", [])]
    assert events == ["failure"]


def test_start_at_the_goal_with_a_heading_is_a_success_once_turned(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        sims: list[Simulator]) -> None:
    """The same mission without the fault: a route of one turn arrives by turning."""
    fault = Fault("", "", ("goal={node: A, heading: S}",), code=0)
    code, summary, records, _ = run_fault(fault, tmp_path, monkeypatch, capsys)
    assert code == 0 and summary["status"] == "SUCCESS" and summary["motions"] == ["U"]
    assert abs(summary["final_heading_deg"] - 270) < 5 and records[-1]["status"] == "SUCCESS"


def test_a_guard_at_the_goal_is_never_a_success_for_the_summary_or_the_trace(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        sims: list[Simulator]) -> None:
    """start = goal with a heading: the route is one turn; a battery low from the start
    ends it before the turn is done; `At goal A?` asks for the heading too."""
    fault = Fault("", "battery low", ("goal={node: A, heading: S}", "sim.battery.full_v=21",
                                      "guards.battery_debounce_s=0.3"))
    code, summary, records, _ = run_fault(fault, tmp_path, monkeypatch, capsys)
    assert code == 1 and summary["status"] == "FAILURE" and summary["reason"] == "battery low"
    assert summary["final_heading_deg"] is not None and abs(summary["final_heading_deg"] - 270) > 5
    assert records[-1]["status"] == "FAILURE" and records[-1]["reason"] == "battery low"


# ----- #29 item 3: signals until the summary ------------------------------------------------
def test_signals_after_the_end_keep_the_summary_and_exit_1(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        sims: list[Simulator]) -> None:
    """SIGTERM ends the mission; then SIGTERM, SIGHUP and SIGINT arrive while the plot is
    being written (after `run_mission`'s own handlers are gone): they are ignored until
    the summary is printed; exit 1, reason `terminated`. (Before, the previous handlers
    were back by then: the default SIGTERM killed the process with 143, no summary.)"""
    from gridbt.telemetry import plot

    escaped: list[int] = []
    real = plot.plot_run

    def plot_run(path: Any, pic: Any) -> None:
        for signum in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT, signal.SIGTERM):
            os.kill(os.getpid(), signum)
        real(path, pic)

    monkeypatch.setattr(plot, "plot_run", plot_run)
    before = {s: signal.signal(s, lambda n, f: escaped.append(n))
              for s in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)}
    try:
        add_observers(monkeypatch, [after(2.0, send(signal.SIGTERM))])
        code = cli.main(["run", LAB, "--json", "--plot", str(tmp_path / "run.png")])
        handlers = {s: signal.getsignal(s) for s in before}
    finally:
        for s, h in before.items():
            signal.signal(s, h)
    out = capsys.readouterr()
    assert escaped == [], "a signal reached the handler gridbt found before the run"
    assert code == 1, out.err
    assert json.loads(out.out)["reason"] == "terminated"
    assert (tmp_path / "run.png").stat().st_size > 0
    assert "Traceback" not in out.err and "error" not in out.err
    # the handlers found before the command are back after it
    assert all(getattr(h, "__module__", "") == __name__ for h in handlers.values())
    assert sims[0].commanded == Velocity(0.0, 0.0, 0.0)


def test_a_signal_before_the_run_begins_interrupts_with_exit_1(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """A signal while the mission is being loaded (nothing moves yet): one line, exit 1."""
    from gridbt.mission import loading

    real = loading.load_mission

    def load(*a: Any, **kw: Any) -> Any:
        os.kill(os.getpid(), signal.SIGTERM)
        return real(*a, **kw)

    monkeypatch.setattr(loading, "load_mission", load)
    escaped: list[int] = []
    before = signal.signal(signal.SIGTERM, lambda n, f: escaped.append(n))
    try:
        code = cli.main(["run", LAB, "--json"])
    finally:
        signal.signal(signal.SIGTERM, before)
    err = capsys.readouterr().err
    assert escaped == []
    assert code == 1 and err.strip().splitlines()[-1] == "gridbt: error: interrupted", err


RHYTHMS = [((signal.SIGTERM, signal.SIGTERM), 0.06), ((signal.SIGTERM, signal.SIGTERM), 0.2),
           ((signal.SIGHUP, signal.SIGHUP), 0.4), ((signal.SIGINT, signal.SIGTERM), 0.1),
           ((signal.SIGTERM, signal.SIGHUP, signal.SIGINT), 0.15)]


@pytest.mark.slow
@pytest.mark.parametrize("signums,gap_s", RHYTHMS,
                         ids=["-".join(signal.Signals(s).name for s in r) + f"@{g}"
                              for r, g in RHYTHMS])
def test_any_rhythm_of_signals_to_a_process_is_exit_1_with_the_summary(
        signums: tuple[int, ...], gap_s: float, tmp_path: Path) -> None:
    """The issue's reproducer, in wall time: `gridbt run --realtime --plot` gets a first
    signal once it is driving, then more `gap_s` apart (they land in the end path, the
    plot and the summary): exit 1, one JSON summary, no traceback."""
    import subprocess
    import sys
    import time

    trace = tmp_path / "trace.jsonl"
    p = subprocess.Popen([sys.executable, "-m", "gridbt", "run", LAB, "--realtime", "--json",
                          "--trace", str(trace), "--plot", str(tmp_path / "run.png")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (
                not trace.exists() or trace.read_text().count("\n") < 20):
            time.sleep(0.05)
        for signum in signums:
            p.send_signal(signum)
            time.sleep(gap_s)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 1, (p.returncode, err)
    summary = json.loads(out)
    assert summary["reason"] in ("terminated", "quit")
    assert "Traceback" not in err


# ----- #29 item 4: an output that cannot be written never loses the mission ---------------
def _full(*a: Any, **kw: Any) -> Any:
    raise OSError(28, "No space left on device")


def fill_plot(mp: pytest.MonkeyPatch) -> None:
    import matplotlib.figure

    mp.setattr(matplotlib.figure.Figure, "savefig", _full)


class _FullFile(io.StringIO):
    def write(self, text: str) -> int:
        raise OSError(28, "No space left on device")


def fill_dot(mp: pytest.MonkeyPatch) -> None:
    from gridbt.cli import cmd_dot

    mp.setattr(cmd_dot, "open", lambda *a, **kw: _FullFile(), raising=False)


OUTPUT_FAULTS = [
    pytest.param("--plot", "run.png", fill_plot, id="--plot, disk full"),
    pytest.param("--dot", "tree.dot", fill_dot, id="--dot, disk full"),
    pytest.param("--mcap", "/dev/full", None, id="--mcap, disk full (/dev/full)"),
    pytest.param("--plot", "/proc/run.png", None, id="--plot in /proc (root)",
                 marks=pytest.mark.skipif(os.geteuid() != 0, reason="as root only")),
    pytest.param("--dot", "/proc/tree.dot", None, id="--dot in /proc (root)",
                 marks=pytest.mark.skipif(os.geteuid() != 0, reason="as root only")),
]


@pytest.mark.parametrize("flag,name,fill", OUTPUT_FAULTS)
def test_an_output_that_fails_after_the_mission_is_one_warning(
        flag: str, name: str, fill: Callable[[pytest.MonkeyPatch], None] | None,
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        sims: list[Simulator]) -> None:
    """The disk is full (or the folder is /proc) once the mission is done: the summary is
    printed, the exit code is the mission's (0), and the output is one warning line."""
    if flag == "--mcap":
        pytest.importorskip("foxglove")
    if flag == "--dot":
        from gridbt.cli.cmd_dot import check_graphviz

        try:
            check_graphviz("--dot", name)
        except Exception:  # noqa: BLE001
            pytest.skip("no Graphviz")
    if fill is not None:
        fill(monkeypatch)
    path = name if name.startswith("/") else str(tmp_path / name)
    code = cli.main(["run", LAB, "--json", flag, path])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert json.loads(out.out)["status"] == "SUCCESS"
    warnings = [line for line in out.err.splitlines() if path in line]
    assert len(warnings) == 1, out.err
    assert warnings[0].startswith(f"gridbt: warning: {flag} {path}: "), warnings
    assert "error" not in out.err.replace(warnings[0], "") and "Traceback" not in out.err
    assert sims[0].commanded == Velocity(0.0, 0.0, 0.0)
