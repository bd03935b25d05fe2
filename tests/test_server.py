"""`panel serve app` really serves the dashboard: pull a session's document and look inside."""

from __future__ import annotations

import threading
import urllib.request

import pytest

pytestmark = pytest.mark.server

NAMED = [
    "torque",
    "torque_pinned",
    "torque_trace",
    "torque_table3",
    "components",
    "speed",
    "pressure",
    "pv",
    "section_chambers",
    "torque_figure",
]


def _in_thread(fn):
    """Run fn in a worker thread (bokeh.client has its own loop; playwright's may be running here)."""
    box = {}

    def target():
        try:
            box["value"] = fn()
        except BaseException as exc:  # re-raised in the test
            box["error"] = exc

    t = threading.Thread(target=target)
    t.start()
    t.join(180)
    if "error" in box:
        raise box["error"]
    return box["value"]


def test_serves_the_document_with_named_plots(app_server):
    with urllib.request.urlopen(app_server.url, timeout=180) as r:
        assert r.status == 200

    def pull():
        import importlib
        import pkgutil

        import panel.models
        from bokeh.client import pull_session

        for mod in pkgutil.iter_modules(panel.models.__path__):  # so that Panel's model types resolve
            try:
                importlib.import_module(f"panel.models.{mod.name}")
            except ImportError:
                pass

        with pull_session(url=app_server.url) as session:
            doc = session.document
            found = {name: doc.get_model_by_name(name) for name in NAMED}
            return {
                "missing": [n for n, m in found.items() if m is None],
                "torque_rows": len(found["torque"].data["output_torque_Nm"]),
                "title": found["torque_figure"].title.text,
            }

    out = _in_thread(pull)
    assert out["missing"] == []
    assert out["torque_rows"] == 361
    assert "Type-I, 240 rpm, 3 bar(g)" in out["title"]
    log = app_server.log
    assert "Error running application handler" not in log
    assert "Traceback" not in log, log


def test_dockerfile_runs_the_tested_command():
    """No Docker engine here: check that the image uses the README's set-up and this server command."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "Dockerfile").read_text()
    base = next(line for line in text.splitlines() if line.startswith("ARG BASE="))  # FROM ${BASE}
    major, minor = base.split(":")[1].split("-")[0].split(".")[:2]
    assert (int(major), int(minor)) >= (3, 12)
    assert ". scripts/venv.sh && pip install -q -e ." in text
    assert "panel serve app --address 0.0.0.0 --port 5006 --allow-websocket-origin" in text
