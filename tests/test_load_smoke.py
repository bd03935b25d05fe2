"""A quick run of the load benchmark (scripts/load_bench.py --quick) against the real server."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.server

ROOT = Path(__file__).resolve().parents[1]


def test_load_bench_quick(tmp_path):
    # in a process of its own: bokeh.client runs event loops, and so does pytest-playwright here
    out_path = tmp_path / "load.json"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "load_bench.py"), "--quick", "--budget", "5", "--json", str(out_path)],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(out_path.read_text())
    for key in ("1_clients", "2_clients", "1_clients_with_slow", "2_clients_with_slow"):
        assert out[key]["timeouts"] == 0, out
        # generous bounds (a shared, loaded machine): a session with an over-budget case in
        # another session must not wait for it
        assert out[key]["worst_ms"] < 5000, out
    assert out["server_cpu_with_slow_sessions"] > 0.5, out  # the slow case really ran
    assert out["server_cpu_after_slow_sessions_closed"] < 0.3, out  # and stopped with its session
