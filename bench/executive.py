"""Executive benchmark: the cost of one behaviour-tree tick, with and without vision.

Runs the lab mission A→I on the simulator and times every `tree.tick()` (the simulator's
physics and rendering happen outside the tick and are not counted). Ticks in which a new
camera frame arrived include detect_line and the controller; the others are the tree
alone. Baselines measured in the same run: a py_trees tree of the same shape built from
trivial behaviours (the library's own overhead), and detect_line alone on the same frames.
Run: `.venv/bin/python bench/executive.py`.

Targets (issue 5): tick without vision ≤ 0.5 ms median; tick + vision + control ≤ 2 ms.

Recording (issue 19): the lab obstacle mission run again with `--mcap` (every Foxglove
channel, camera frames JPEG-encoded); each executive step is timed (sense, tick, safe
stop, trace record) apart from the recorder, and the recorder alone. Target: recording
costs at most 20 % of a tick's time (totals over the run).
"""

from __future__ import annotations

import contextlib
import statistics
import sys
import tempfile
import time
from pathlib import Path

import py_trees

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gridbt.app.runner import RunOptions, run_mission  # noqa: E402
from gridbt.executive.loop import Executive  # noqa: E402
from gridbt.mission.loading import load_mission  # noqa: E402
from gridbt.perception.detector import detect_line  # noqa: E402

LAB = Path(__file__).resolve().parents[1] / "missions" / "lab_a_to_i.yaml"
DG = LAB.with_name("lab_obstacle_dg.yaml")


def bare_tree_tick_ms(shape: py_trees.behaviour.Behaviour, n: int = 2000) -> float:
    """Median tick of a tree with the same shape made of trivial py_trees behaviours."""
    def clone(node):
        if isinstance(node, py_trees.composites.Composite):
            # the plain py_trees composite of the same kind (gridbt's own, e.g. Route, add
            # checks on their children that the trivial copies would not pass)
            kind = next(k for k in (py_trees.composites.Sequence, py_trees.composites.Selector,
                                    py_trees.composites.Parallel) if isinstance(node, k))
            if kind is py_trees.composites.Parallel:
                copy = kind(node.name, policy=node.policy)
            else:
                copy = kind(node.name, memory=getattr(node, "memory", False))
            copy.add_children([clone(c) for c in node.children])
            return copy
        return py_trees.behaviours.Running(node.name) if node.name.startswith(("Follow", "Turn")) \
            else py_trees.behaviours.Failure(node.name)

    root = clone(shape)
    tree = py_trees.trees.BehaviourTree(root)
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        tree.tick()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1000.0


@contextlib.contextmanager
def instrumented(hook):
    """Call `hook(executive)` once each run's executive is set up (observers get only the
    tick records; the bench times the executive's own methods)."""
    setup = Executive.setup

    def hooked(self) -> None:
        setup(self)
        hook(self)

    Executive.setup = hooked
    try:
        yield
    finally:
        Executive.setup = setup


def main() -> int:
    py_trees.blackboard.Blackboard.clear()
    mission = load_mission(LAB)
    plain: list[float] = []
    vision: list[float] = []
    frames = []
    state = {"obs": None}

    def instrument(ex) -> None:
        tick = ex.tree.tick

        def timed_tick(*a, **k):
            t0 = time.perf_counter()
            tick(*a, **k)
            dt = time.perf_counter() - t0
            obs = ex.line
            if obs is not state["obs"]:
                vision.append(dt)
                frame = ex.bb.get("frame")
                if frame is not None and len(frames) < 400:
                    frames.append(frame.image)
            else:
                plain.append(dt)
            state["obs"] = obs

        ex.tree.tick = timed_tick

    with instrumented(instrument):
        summary, ex = run_mission(mission, RunOptions())
    if summary.status != "SUCCESS":
        print(f"mission failed: {summary.reason}")
        return 1
    cam = ex.context.camera_model
    vis_only = []
    for img in frames * 3:
        t0 = time.perf_counter()
        detect_line(img, cam, mission.vision)
        vis_only.append(time.perf_counter() - t0)
    bare = bare_tree_tick_ms(ex.tree.root)
    med_plain = statistics.median(plain) * 1000.0
    med_vis = statistics.median(vision) * 1000.0
    med_det = statistics.median(vis_only) * 1000.0
    rows = [
        ("tick without vision", med_plain, f"{med_plain / bare:5.1f}× bare py_trees tree",
         med_plain <= 0.5),
        ("tick + vision + control", med_vis, f"{med_vis / med_det:5.1f}× detect_line alone",
         med_vis <= 2.0),
        ("bare py_trees tree (same shape)", bare, "baseline", True),
        ("detect_line alone (same frames)", med_det, "baseline", True),
    ]
    print(f"lab mission: {summary.ticks} ticks ({len(plain)} without a new frame, "
          f"{len(vision)} with one), {summary.time_s:.1f} s simulated")
    print(f"{'what':34} {'median ms':>10}  ratio")
    for name, ms, ratio, ok in rows:
        print(f"{name:34} {ms:10.3f}  {ratio}{'' if ok else '   ABOVE TARGET'}")
    print(f"p95 tick + vision: {sorted(vision)[int(0.95 * len(vision))] * 1000:.3f} ms; "
          f"tick budget at {mission.executive.tick_hz:g} Hz: "
          f"{1000.0 / mission.executive.tick_hz:.0f} ms")
    ticks, step_ms, record_ms, rec_ms = recording_cost()
    share = rec_ms / step_ms
    print(f"recording, obstacle mission ({ticks} ticks): tick without recording "
          f"{step_ms / ticks:.3f} ms mean (of it, the trace record with tree keys "
          f"{record_ms / ticks:.3f} ms); MCAP recorder {rec_ms / ticks:.3f} ms mean = "
          f"{share:.1%} of a tick (target ≤ 20 %){'' if share <= 0.2 else '   ABOVE TARGET'}")
    return 0


def recording_cost() -> tuple[int, float, float, float]:
    """(ticks, step ms, record-building ms, recorder ms), totals over the DG mission."""
    from gridbt.telemetry.recording import RunRecorder, Sinks

    py_trees.blackboard.Blackboard.clear()
    mission = load_mission(DG)
    steps: list[float] = []
    records: list[float] = []
    recorder_times: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        recorder = RunRecorder(Sinks(Path(tmp) / "bench.mcap"))

        def timed_recorder(rec) -> None:
            t0 = time.perf_counter()
            recorder(rec)
            recorder_times.append(time.perf_counter() - t0)

        def instrument(ex) -> None:
            step, record = ex.step, ex._record

            def timed_step():
                n = len(recorder_times)
                t0 = time.perf_counter()
                status = step()
                dt = time.perf_counter() - t0
                steps.append(dt - sum(recorder_times[n:]))  # the tick without recording
                return status

            def timed_record():
                t0 = time.perf_counter()
                out = record()
                records.append(time.perf_counter() - t0)
                return out

            ex.step, ex._record = timed_step, timed_record

        try:
            with instrumented(instrument):
                summary, _ = run_mission(mission, RunOptions(observers=[timed_recorder]))
        finally:
            recorder.close()
    n = len(steps)
    rec_ms = sum(recorder_times[-n:]) * 1000.0
    return summary.ticks, sum(steps) * 1000.0, sum(records[-n:]) * 1000.0, rec_ms


if __name__ == "__main__":
    sys.exit(main())
