"""A quick run of the load benchmark (scripts/load_bench.py --quick) against the real server."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.server

ROOT = Path(__file__).resolve().parents[1]


def test_load_bench_quick(monkeypatch):
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import load_bench
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    out = load_bench.main(["--quick", "--budget", "5"])
    for key in ("1_clients", "2_clients", "1_clients_with_slow", "2_clients_with_slow"):
        assert out[key]["timeouts"] == 0, out
        # generous bounds (a shared, loaded machine): a session with an over-budget case in
        # another session must not wait for it
        assert out[key]["worst_ms"] < 5000, out
    assert out["server_cpu_with_slow_sessions"] > 0.5, out  # the slow case really ran
    assert out["server_cpu_after_slow_sessions_closed"] < 0.3, out  # and stopped with its session
