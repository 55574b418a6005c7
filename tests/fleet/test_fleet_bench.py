"""bench/fleet.py still runs against the code it measures (smallest settings): its table is
printed with every row measured, without a traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.conftest import ROOT

pytestmark = pytest.mark.slow


def test_fleet_bench_prints_latency_rows_beside_bare_mqtt() -> None:
    p = subprocess.run([sys.executable, str(ROOT / "bench" / "fleet.py"), "--quick", "--sizes",
                        "1", "2"], capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert "Traceback" not in p.stderr, p.stderr[-3000:]
    assert p.returncode == 0, p.stderr[-2000:]
    for row in ("bare MQTT (baseline)", "state latency, N = 1", "state latency, N = 2"):
        assert row in p.stdout, (row, p.stdout)
    assert "nan" not in p.stdout.lower(), p.stdout
