"""The Dockerfile's hardening, checked on the file (no Docker engine runs here)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TEXT = (ROOT / "Dockerfile").read_text()
LINES = [line.strip() for line in TEXT.splitlines() if line.strip() and not line.strip().startswith("#")]


def test_base_image_has_an_exact_version_tag():
    # the base is a build argument (CI builds on a Debian-made base); its default is the official image
    (arg,) = [line for line in LINES if line.startswith("ARG BASE=")]
    assert LINES.index(arg) < LINES.index("FROM ${BASE}")
    image = arg.split("=", 1)[1]
    assert re.fullmatch(r"python:3\.1[2-9]\.\d+-slim(-[a-z]+)?(@sha256:[0-9a-f]{64})?", image), image


def test_constraints_file_is_used_and_up_to_date():
    assert "constraints.txt" in TEXT and "PIP_CONSTRAINT=" in TEXT
    assert any(line.startswith("COPY") and "constraints.txt" in line for line in LINES)
    pins = [line for line in (ROOT / "constraints.txt").read_text().splitlines() if not line.startswith("#")]
    assert all(re.fullmatch(r"[a-z0-9-]+==[\w.+-]+", p) for p in pins), pins
    names = {p.split("==")[0] for p in pins}
    assert {"panel", "bokeh", "numpy", "scipy", "pandas", "coolprop", "numba", "tornado"} <= names
    # generated from pyproject.toml and the tested environment: regenerating changes nothing
    check = subprocess.run([sys.executable, str(ROOT / "scripts" / "constraints.py"), "--check"])
    assert check.returncode == 0, "constraints.txt is out of date: run python scripts/constraints.py"


def test_healthcheck_and_liveness_endpoint():
    (hc,) = [line for line in LINES if line.startswith("HEALTHCHECK")]
    assert "--interval=" in hc and "--timeout=" in hc
    assert "/liveness" in TEXT and "--liveness" in TEXT


def test_websocket_limit_above_the_upload_limit():
    from rvmodel.io.measured import MAX_TRACE_BYTES

    m = re.search(r"--websocket-max-message-size[ =](\d+)", TEXT)
    assert m and int(m.group(1)) > 4 / 3 * MAX_TRACE_BYTES * 2  # base64, with room to spare


def test_app_files_are_read_only_for_the_runtime_user():
    user = [line for line in LINES if line.startswith("USER ")]
    assert user == ["USER rv"]
    before_user = TEXT[: TEXT.index("USER rv")]
    assert "chown -R rv /srv/rvmodel/app" not in TEXT
    assert re.search(r"chmod -R a-w\S* [^\n]*/srv/rvmodel/app", before_user)
    assert re.search(r"chown -R root:root [^\n]*/srv/rvmodel/app", before_user)


def test_read_only_root_run_is_documented():
    page = (ROOT / "docs" / "container.md").read_text()
    assert "--read-only" in TEXT and "--tmpfs /tmp" in TEXT
    assert "docker run --init --read-only --tmpfs /tmp" in page
