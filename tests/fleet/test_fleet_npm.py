"""A second third-party master: the npm `vda-5050-lib` MasterController (VDA 5050 2.0) drives
`gridbt agv --vda-version 2.0` over mosquitto (slow; where node and the package exist:
.ci/run installs it into .ci-node/, or set GRIDBT_NODE_MODULES to a node_modules folder)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import LAB, ROOT
from tests.fleet.fleet_kit import mosquitto_broker

pytestmark = pytest.mark.slow


def node_modules() -> Path | None:
    for folder in (os.environ.get("GRIDBT_NODE_MODULES"), str(ROOT / ".ci-node" /
                                                               "node_modules")):
        if folder and (Path(folder) / "vda-5050-lib").is_dir():
            return Path(folder)
    return None


def test_npm_master_sees_the_order_processed() -> None:
    modules = node_modules()
    if shutil.which("node") is None or modules is None:
        pytest.skip("node or the npm package vda-5050-lib is not installed")
    with mosquitto_broker() as port:
        agv = subprocess.Popen(
            [sys.executable, "-m", "gridbt", "agv", str(LAB), "--serial-number", "r1",
             "--vda-version", "2.0", "--broker", f"mqtt://127.0.0.1:{port}"], cwd=ROOT,
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            master = subprocess.run(
                ["node", str(ROOT / "tests" / "fleet" / "js" / "vda5050_master.cjs"),
                 f"mqtt://127.0.0.1:{port}"], capture_output=True, text=True, timeout=90,
                env={**os.environ, "NODE_PATH": str(modules)})
            events = [json.loads(line) for line in master.stdout.splitlines()
                      if line.startswith("{")]
            assert master.returncode == 0, (master.stdout, master.stderr[-2000:])
            done = [e for e in events if e["event"] == "processed"]
            assert done and done[0]["error"] is None and done[0]["lastNodeId"] == "G"
            assert [e["nodeId"] for e in events if e["event"] == "node"] == ["A", "D", "G"][
                -len([e for e in events if e["event"] == "node"]):]
            assert {"actionId": "w1", "status": "FINISHED"} in [
                {k: e[k] for k in ("actionId", "status")} for e in events
                if e["event"] == "action"]
            agv.send_signal(signal.SIGTERM)
            assert agv.wait(15) == 0
        finally:
            if agv.poll() is None:
                agv.kill()
                agv.wait(5)
