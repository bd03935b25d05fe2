"""A smoke run of the load benchmark's code path (scripts/load_bench.py --quick) against the real server.

Behaviour only: the benchmark runs to its end against ``panel serve app``, and every
parameter change of every client, alone and beside a session running an over-budget case,
gets its new result (none lost or timed out at the benchmark's 60 s per change). Its speed
figures (release→update times, server CPU) depend on the machine and its load: they are the
benchmark's output, quoted in docs/testing.md, not asserted here. That a closed session's
run stops is asserted without a clock in tests/test_app_hardening.py.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.server, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]


def test_load_bench_quick_runs_and_every_update_arrives(tmp_path):
    # in a process of its own: bokeh.client runs event loops, and so does pytest-playwright here
    out_path = tmp_path / "load.json"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "load_bench.py"), "--quick", "--budget", "5", "--json", str(out_path)],
        capture_output=True, text=True, timeout=900, cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(out_path.read_text())
    for key, clients in (("2_clients", 2), ("2_clients_with_slow", 2)):
        assert out[key]["n"] == 3 * clients, out  # --quick: 3 changes per client
        assert out[key]["timeouts"] == 0, out
        assert out[key]["median_ms"] > 0 and out[key]["worst_ms"] >= out[key]["median_ms"], out
    assert out["cores"] == os.cpu_count()
    for key in ("server_cpu_with_slow_sessions", "server_cpu_after_slow_sessions_closed"):
        assert out[key] >= 0.0, out  # measured and reported (by the benchmark, not judged here)
