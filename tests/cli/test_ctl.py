"""The control channel (`gridbt run --control`, `gridbt ctl`), the operator keys without the
display, and the run's inputs checked before anything moves."""

from __future__ import annotations

import contextlib
import json
import os
import pty
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gridbt.app import runner
from gridbt.bt.context import Operator
from gridbt.cli import main as cli
from gridbt.errors import InputError
from gridbt.operator.channel import (
    MAX_REQUEST,
    STATUS_KEYS,
    ControlServer,
    describe_status,
    parse_request,
    request,
)
from tests.conftest import LAB, ROOT

pytestmark = pytest.mark.usefixtures("no_leaked_threads")
SYSTEM_PYTHON = "/usr/bin/python3"
AS_NOBODY = pytest.mark.skipif(os.geteuid() != 0 or not os.access(SYSTEM_PYTHON, os.X_OK),
                               reason="needs root and a system python to run as another user")


def raw(path: str, data: bytes, wait_s: float = 3.0) -> dict[str, Any]:
    """Send bytes as they are; the answer line."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(wait_s)
        s.connect(path)
        if data:
            s.sendall(data)
        out = b""
        while b"\n" not in out:
            chunk = s.recv(4096)
            if not chunk:
                break
            out += chunk
    return json.loads(out)


@pytest.fixture
def server() -> Iterator[ControlServer]:
    srv = ControlServer(Operator())
    srv.start()
    try:
        yield srv
    finally:
        srv.close()


# ----- requests -------------------------------------------------------------------------
@pytest.mark.parametrize("line,cmd,why", [
    (b'{"cmd": "pause"}', "pause", ""), (b'{"cmd":"status"}', "status", ""),
    (b"pause", None, "not JSON"), (b"\xff\xfe", None, "not UTF-8"),
    (b"[1, 2]", None, "not a JSON object"), (b'{"cmd": "fly"}', None, "unknown command 'fly'"),
    (b'{"cmd": "quit", "force": true}', None, "unknown key 'force'"),
    (b'{"cmd": ["pause"]}', None, "unknown command"), (b"[" * 100000, None, "not JSON"),
])
def test_requests_are_small_json_lines(line: bytes, cmd: str | None, why: str) -> None:
    got, reason = parse_request(line)
    assert got == cmd and why in reason


def test_commands_drive_the_operator_and_status_answers(server: ControlServer) -> None:
    assert server.path is not None
    reply = request(server.path, "status")
    assert reply["ok"] and reply["state"] == "starting"  # before the first tick
    assert set(STATUS_KEYS) <= set(reply)
    assert request(server.path, "pause") == {"ok": True, "cmd": "pause"}
    assert server.operator.paused
    request(server.path, "resume")
    assert not server.operator.paused
    request(server.path, "quit")
    assert server.operator.quit_requested


def test_garbage_is_refused_logged_and_serving_goes_on(
        server: ControlServer, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    import gridbt.operator.channel

    monkeypatch.setattr(gridbt.operator.channel, "REQUEST_TIMEOUT_S", 0.2)
    path = server.path
    assert path is not None
    for data, why in ((b"hello\n", "not JSON"), (b'{"cmd": "reboot"}\n', "unknown command"),
                      (b"x" * (MAX_REQUEST + 10), "longer than"), (b"", "no request within"),
                      (b"\x00\x01\x02\n", "not JSON")):
        reply = raw(path, data)
        assert reply["ok"] is False and why in reply["error"], (data[:20], reply)
    assert len(server.refused) == 5
    assert request(path, "status")["ok"]  # still serving
    err = capsys.readouterr().err
    assert err.count("gridbt: control: refused a request") == 5


def test_the_socket_is_private_and_removed_at_the_end() -> None:
    srv = ControlServer(Operator())
    srv.start()
    path = srv.path
    assert path is not None
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert stat.S_IMODE(os.stat(os.path.dirname(path)).st_mode) == 0o700
    srv.close()
    assert not os.path.exists(path) and not os.path.exists(os.path.dirname(path))


def _as_nobody(path: str) -> subprocess.CompletedProcess[str]:
    code = ("import json, socket, sys\n"
            "s = socket.socket(socket.AF_UNIX)\n"
            "try:\n"
            f"    s.connect({path!r})\n"
            "except OSError as e:\n"
            "    print(json.dumps({'connect': type(e).__name__})); sys.exit()\n"
            # the server may refuse (answer and close) before the request is sent: then
            # sending fails, and the answer already queued is still there to read
            "try:\n"
            "    s.sendall(b'{\"cmd\": \"quit\"}\\n')\n"
            "except OSError:\n"
            "    pass\n"
            "print(s.recv(4096).decode().strip())\n")
    # the system's python: another user may not enter this virtualenv's folders
    return subprocess.run([SYSTEM_PYTHON, "-c", code], capture_output=True, text=True,
                          timeout=20, preexec_fn=lambda: (os.setgid(65534), os.setuid(65534)))


@AS_NOBODY
def test_another_user_cannot_connect(server: ControlServer) -> None:
    assert server.path is not None
    out = json.loads(_as_nobody(server.path).stdout)
    assert out == {"connect": "PermissionError"}
    assert not server.operator.quit_requested


@AS_NOBODY
@pytest.mark.skipif(not hasattr(socket, "SO_PEERCRED"), reason="needs SO_PEERCRED")
def test_another_user_is_refused_even_where_the_mode_would_let_them(
        server: ControlServer) -> None:
    """Were the socket left open to all (mode 0666 in a 0755 folder), a peer of another uid
    is still refused."""
    assert server.path is not None
    os.chmod(os.path.dirname(server.path), 0o755)
    os.chmod(server.path, 0o666)
    out = json.loads(_as_nobody(server.path).stdout)
    assert out["ok"] is False and "uid 65534" in out["error"]
    assert not server.operator.quit_requested


# ----- --control PATH and `gridbt ctl` without a run -----------------------------------------
def _long(tmp_path: Path) -> str:
    return str(tmp_path / ("s" * 120))


@pytest.mark.parametrize("make,needle", [
    (lambda t: "/no/such/dir/c.sock", "folder /no/such/dir does not exist"),
    (_long, "at most 107 bytes"),
    (lambda t: (t / "f.txt").write_text("x") and str(t / "f.txt"), "exists and is not a socket"),
])
def test_bad_control_paths_exit_2_before_anything_opens(
        make: Any, needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    opened: list[bool] = []
    monkeypatch.setattr(runner, "open_robot", lambda *a, **k: opened.append(True))
    assert cli.main(["run", str(LAB), "--control", make(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not opened


def test_a_socket_left_by_a_killed_run_is_replaced(tmp_path: Path) -> None:
    path = str(tmp_path / "c.sock")
    stale = socket.socket(socket.AF_UNIX)
    stale.bind(path)
    stale.close()  # bound, never listening, not removed: what a killed run leaves
    srv = ControlServer(Operator(), path)
    srv.start()
    try:
        assert request(path, "status")["ok"]
        with pytest.raises(InputError, match="another run is listening"):
            ControlServer(Operator(), path).open()
    finally:
        srv.close()
    assert not os.path.exists(path)


def test_ctl_without_a_run_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["ctl", str(tmp_path / "none.sock"), "status"]) == 2
    assert "no run is listening there" in capsys.readouterr().err
    assert cli.main(["ctl", str(tmp_path / "none.sock"), "jump"]) == 2


def test_status_reads_for_a_person() -> None:
    line = describe_status({"state": "running", "active": "Follow line D→G", "last_node": "D",
                            "next_node": "G", "edge": ["D", "G"], "time_s": 7.25,
                            "battery_v": 24.4, "replans": 1})
    assert line == ("running: Follow line D→G, D→G (last D, next G), 7.2 s, battery 24.4 V, "
                    "1 re-plan")


# ----- inputs first -------------------------------------------------------------------------
@pytest.mark.parametrize("args,needle", [
    (["--plot", "/no/such/dir/x.png"], "--plot /no/such/dir/x.png: folder /no/such/dir"),
    (["--plot", "PLOTDIR"], "is a folder"),
    (["--trace", "/no/such/dir/t.jsonl"], "--trace"),
    (["--dot", "/no/such/dir/t.dot"], "--dot"),
    (["--mcap", "/no/such/dir/r.mcap"], "--mcap"),
    (["--set", "sim.operator_script=[[1, jump]]"], "sim.operator_script[0][1]"),
    (["--set", "grid={nodes: {A: [0, 0], I: [1000, 1000]}, edges: [[A, I, 1]]}"], "diagonal"),
])
def test_every_input_is_checked_before_anything_moves(
        args: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A bad output path or input is exit 2 at once: the robot is never opened, nothing
    ticks, no control socket is left."""
    opened: list[bool] = []
    monkeypatch.setattr(runner, "open_robot", lambda *a, **k: opened.append(True))
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    args = [str(tmp_path) if a == "PLOTDIR" else a for a in args]
    assert cli.main(["run", str(LAB), *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1, err
    assert not opened
    assert not list(tmp_path.glob("gridbt-*"))  # no socket folder left


def test_without_a_terminal_the_run_says_the_keys_are_off(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["run", str(LAB), "--json", "--set", "executive.max_time_s=0.5"]) == 1
    err = capsys.readouterr().err
    assert "keys are off (stdin is not a terminal)" in err
    assert "gridbt ctl /" in err and "kill -TERM" in err


# ----- end to end, in wall time ---------------------------------------------------------------
def wait_for(cond: Any, timeout: float = 20.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.05)
    return False


def records(trace: Path) -> list[dict[str, Any]]:
    return [json.loads(x) for x in trace.read_text().splitlines() if x.endswith("}")]


@pytest.mark.slow
def test_ctl_pauses_resumes_and_quits_a_realtime_run(tmp_path: Path) -> None:
    sock, trace = tmp_path / "c.sock", tmp_path / "t.jsonl"
    p = subprocess.Popen([sys.executable, "-m", "gridbt", "run", str(LAB), "--realtime",
                          "--json", "--control", str(sock), "--trace", str(trace)],
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         stdin=subprocess.DEVNULL)

    def ctl(*a: str) -> tuple[int, str]:
        out = subprocess.run([sys.executable, "-m", "gridbt", "ctl", str(sock), *a], cwd=ROOT,
                             capture_output=True, text=True, timeout=20)
        return out.returncode, out.stdout + out.stderr

    try:
        assert wait_for(lambda: sock.exists() and trace.exists() and trace.stat().st_size > 0)
        assert stat.S_IMODE(os.stat(sock).st_mode) == 0o600
        assert wait_for(lambda: len(records(trace)) > 30)  # 1.5 s along A→D
        code, out = ctl("status", "--json")
        status = json.loads(out)
        assert code == 0 and status["state"] == "running" and status["edge"] == ["A", "D"]
        assert status["active"] == "Follow line A→D" and status["last_node"] == "A"
        assert status["next_node"] == "D" and status["replans"] == 0
        assert status["time_s"] > 1.0 and 20 < status["battery_v"] < 26
        assert ctl("pause") == (0, "paused\n")
        time.sleep(1.5)
        code, out = ctl("status")
        assert code == 0 and out.startswith("paused: Hold still"), out
        held = [r for r in records(trace)[-10:]]
        assert all(r["setpoint"] == [0.0, 0.0, 0.0] for r in held)
        assert raw(str(sock), b"let me in\n")["ok"] is False  # refused, the run goes on
        assert ctl("resume")[0] == 0
        assert wait_for(lambda: records(trace)[-1]["setpoint"][0] > 50.0, 5.0)
        assert ctl("quit")[0] == 0
        out, err = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 1, err
    summary = json.loads(out)
    assert summary["status"] == "FAILURE" and summary["reason"] == "quit"
    recs = records(trace)
    assert recs[0]["control"] == str(sock)
    seen = [(e["event"], e.get("cmd")) for r in recs for e in r.get("events", [])
            if e["event"].startswith("control")]
    assert seen == [("control", "pause"), ("control refused", None), ("control", "resume"),
                    ("control", "quit")]
    assert "refused a request: not JSON" in err
    assert not sock.exists()


@pytest.mark.slow
def test_keys_work_on_a_terminal_without_the_display(tmp_path: Path) -> None:
    """stdin a terminal, stdout a pipe (--json): p pauses, p resumes, q quits."""
    sock, trace = tmp_path / "c.sock", tmp_path / "t.jsonl"
    master, slave = pty.openpty()
    p = subprocess.Popen([sys.executable, "-m", "gridbt", "run", str(LAB), "--realtime",
                          "--json", "--control", str(sock), "--trace", str(trace)],
                         cwd=ROOT, stdin=slave, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    os.close(slave)
    try:
        assert wait_for(lambda: sock.exists() and trace.exists() and len(records(trace)) > 20)
        os.write(master, b"p")
        assert wait_for(lambda: request(str(sock), "status")["state"] == "paused", 5.0)
        os.write(master, b"p")
        assert wait_for(lambda: request(str(sock), "status")["state"] == "running", 5.0)
        os.write(master, b"q")
        out, err = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.send_signal(signal.SIGKILL)
            p.wait()
        os.close(master)
    assert p.returncode == 1, err
    assert json.loads(out)["reason"] == "quit"
    assert "gridbt: keys: space or p pause/resume, q quit" in err
    assert "keys are off" not in err


# ----- #29 item 8: not starved, not taken over, the answer untrusted ---------------------------
def _idle(path: str, n: int) -> list[socket.socket]:
    out = []
    for _ in range(n):
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.connect(path)
        out.append(s)
    return out


@contextlib.contextmanager
def _trickler(path: str, every_s: float) -> Iterator[list[int]]:
    """A client sending one byte of a request every `every_s` (and reconnecting when cut
    off); yields how many times it was cut off."""
    stop = threading.Event()
    cut: list[int] = [0]

    def run() -> None:
        while not stop.is_set():
            with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
                try:
                    s.connect(path)
                    for byte in b'{"cmd": "status"}':
                        if stop.wait(every_s):
                            return
                        s.sendall(bytes([byte]))
                except OSError:
                    cut[0] += 1
                    continue

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        yield cut
    finally:
        stop.set()
        thread.join()


@pytest.mark.hil  # asserts on wall time
@pytest.mark.parametrize("idle", [20, 40], ids=["20 idle", "40 idle (over the limit)"])
def test_quit_gets_through_idle_and_trickling_clients(server: ControlServer,
                                                      idle: int) -> None:
    """The issue's clients: idle ones holding connections, one sending a byte every 0.8 s.
    Before, the server took one connection at a time with 1 s per recv: `quit` waited
    behind them for the whole mission."""
    assert server.path is not None
    sockets = _idle(server.path, idle)
    try:
        with _trickler(server.path, 0.8):
            time.sleep(0.1)
            t0 = time.monotonic()
            assert request(server.path, "quit", timeout_s=2.0) == {"ok": True, "cmd": "quit"}
            assert time.monotonic() - t0 < 1.0
            assert server.operator.quit_requested
            assert request(server.path, "pause", timeout_s=2.0)["ok"]
    finally:
        for s in sockets:
            s.close()


def test_a_trickling_client_is_cut_off_at_the_whole_request_deadline(
        server: ControlServer, monkeypatch: pytest.MonkeyPatch) -> None:
    import gridbt.operator.channel as channel

    monkeypatch.setattr(channel, "REQUEST_TIMEOUT_S", 0.3)
    assert server.path is not None
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.connect(server.path)
        s.settimeout(2.0)
        t0 = time.monotonic()
        for byte in b'{"cmd": ':  # one byte every 0.1 s: each recv is quick, the whole not
            try:
                s.sendall(bytes([byte]))
            except OSError:  # cut off (the answer is waiting to be read)
                break
            time.sleep(0.1)
            if time.monotonic() - t0 > 0.5:
                break
        reply = json.loads(s.recv(4096).partition(b"\n")[0])
    assert reply["ok"] is False and "not complete within 0.3 s" in reply["error"]


@pytest.mark.slow
def test_ctl_quit_ends_a_run_whose_socket_holds_20_idle_and_a_trickling_client(
        tmp_path: Path) -> None:
    """Must show (#29): `gridbt ctl SOCKET quit` ends a live run (simulator in wall time)
    whose socket holds 20 idle connections and one trickling a byte every 0.8 s."""
    sock = str(tmp_path / "c.sock")
    trace = tmp_path / "t.jsonl"
    run = subprocess.Popen([sys.executable, "-m", "gridbt", "run", str(LAB), "--realtime",
                            "--json", "--control", sock, "--trace", str(trace)], cwd=ROOT,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sockets: list[socket.socket] = []
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not (
                trace.exists() and trace.read_text().count("\n") > 10):
            time.sleep(0.05)
        sockets = _idle(sock, 20)
        with _trickler(sock, 0.8):
            time.sleep(0.5)
            ctl = subprocess.run([sys.executable, "-m", "gridbt", "ctl", sock, "quit"],
                                 cwd=ROOT, capture_output=True, text=True, timeout=30)
            out, err = run.communicate(timeout=30)
    finally:
        for s in sockets:
            s.close()
        if run.poll() is None:
            run.kill()
            run.wait()
    assert ctl.returncode == 0, ctl.stderr
    assert ctl.stdout.strip() == "quit asked for"
    assert run.returncode == 1, err
    summary = json.loads(out)
    assert summary["reason"] == "quit" and summary["time_s"] < 20


def _socket_at(path: str, listening: bool) -> socket.socket | None:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.bind(path)
    if listening:
        s.listen(1)
        return s
    s.close()
    return None


@pytest.mark.parametrize("listening", [True, False], ids=["live", "stale"])
def test_another_users_socket_is_never_unlinked(listening: bool, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """A socket that is not ours (here: the run believes it is another uid) is exit 2
    naming its owner, live or stale, and stays where it is."""
    import gridbt.operator.channel as channel

    path = str(tmp_path / "c.sock")
    live = _socket_at(path, listening)
    monkeypatch.setattr(channel, "_my_uid", lambda: os.geteuid() + 1)
    try:
        code = cli.main(["run", str(LAB), "--control", path])
    finally:
        if live is not None:
            live.close()
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert f"a socket of uid {os.geteuid()}" in err or "(uid " in err, err
    assert stat.S_ISSOCK(os.lstat(path).st_mode)  # not removed


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to make another user's socket")
@pytest.mark.parametrize("listening", [True, False], ids=["live", "stale"])
def test_a_socket_of_nobody_in_a_sticky_folder_is_exit_2(
        listening: bool, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The issue's case: /tmp-like folder (mode 1777), a socket owned by nobody. A live one
    could not even be connected to (mode 0600) and was taken for stale and unlinked."""
    folder = tmp_path / "shared"
    folder.mkdir()
    os.chmod(folder, 0o1777)
    path = str(folder / "c.sock")
    live = _socket_at(path, listening)
    os.chown(path, 65534, 65534)
    os.chmod(path, 0o600)
    try:
        code = cli.main(["run", str(LAB), "--control", path])
    finally:
        if live is not None:
            live.close()
    err = capsys.readouterr().err
    assert code == 2 and "(uid 65534)" in err and len(err.strip().splitlines()) == 1, err
    assert "PermissionError" not in err and os.lstat(path).st_uid == 65534


def test_close_leaves_a_socket_that_replaced_ours(tmp_path: Path) -> None:
    path = str(tmp_path / "c.sock")
    srv = ControlServer(Operator(), path)
    srv.start()
    os.unlink(path)
    other = _socket_at(path, True)  # someone else's socket now at the path
    try:
        srv.close()
        assert os.path.exists(path)
    finally:
        assert other is not None
        other.close()


@contextlib.contextmanager
def _fake_run(path: str, answer: bytes) -> Iterator[None]:
    """A listener that answers every request with `answer` (what a hostile or broken
    process at the socket could say)."""
    lst = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    lst.bind(path)
    lst.listen(4)
    lst.settimeout(5.0)

    def serve() -> None:
        with contextlib.suppress(OSError):
            conn, _ = lst.accept()
            with conn:
                conn.recv(4096)
                conn.sendall(answer)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield
    finally:
        thread.join(timeout=6)
        lst.close()


GOOD = {"ok": True, "cmd": "status", "state": "running", "active": "Follow line A→D",
        "last_node": "A", "next_node": "D", "edge": ["A", "D"], "time_s": 1.5,
        "battery_v": 24.1, "replans": 0}


@pytest.mark.parametrize("answer,why", [
    (json.dumps(GOOD | {"time_s": "12"}).encode(), "time_s: expected a number"),
    (json.dumps(GOOD | {"edge": 5}).encode(), "edge: expected two node names"),
    (json.dumps(GOOD | {"battery_v": [1]}).encode(), "battery_v"),
    (json.dumps(GOOD | {"replans": 1.5}).encode(), "replans"),
    (json.dumps(GOOD | {"state": {"x": 1}}).encode(), "state"),
    (json.dumps(GOOD | {"ok": "yes"}).encode(), "ok: expected true or false"),
    (json.dumps({"cmd": "status"}).encode(), "no 'ok'"),
    (b'{"ok": true, "time_s": ' + b"9" * 5000 + b"}", "no answer"),
    (b"[" * 100000, "no answer"),
    (b'{"ok": false, "error": ["x"]}', "error: expected a string"),
], ids=["time_s a string", "edge a number", "battery a list", "replans a fraction",
        "state an object", "ok a string", "no ok", "5000 digits", "deep", "error a list"])
def test_ctl_takes_the_answer_as_untrusted(answer: bytes, why: str, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    path = str(tmp_path / "c.sock")
    with _fake_run(path, answer + b"\n"):
        code = cli.main(["ctl", path, "status"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith("gridbt: error: ") and why in err, err
    assert "Traceback" not in err and "internal error" not in err


def test_ctl_shows_a_good_answer(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = str(tmp_path / "c.sock")
    with _fake_run(path, json.dumps(GOOD).encode() + b"\n"):
        assert cli.main(["ctl", path, "status"]) == 0
    assert capsys.readouterr().out.startswith("running: Follow line A→D, A→D")
