"""`panel serve app` really serves the dashboard: pull a session's document and look inside."""

from __future__ import annotations

import sys
import threading
import urllib.request
from pathlib import Path

import pytest

pytestmark = pytest.mark.server
ROOT = Path(__file__).resolve().parents[1]

#: In the document a new session is first sent: the output torque with its overlays.
NAMED = ["torque", "torque_pinned", "torque_trace", "torque_table3", "torque_figure"]
#: Sent once the browser has shown that (app.dashboard: Dashboard._fill_deferred); a client
#: that never shows the page, as this one, does not get them (tests/test_browser.py checks
#: that a browser does).
DEFERRED = ["components", "speed", "pressure", "pv", "section_chambers"]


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
            out = {
                "missing": [n for n, m in found.items() if m is None],
                "deferred_sent": [n for n in DEFERRED if doc.get_model_by_name(n) is not None],
                "torque_rows": len(found["torque"].data["output_torque_Nm"]),
                "title": found["torque_figure"].title.text,
            }
        # a client that says it has shown the page, as a browser does, gets the rest
        if str(ROOT / "scripts") not in sys.path:
            sys.path.insert(0, str(ROOT / "scripts"))
        from load_bench import Client

        client = Client(app_server.url)
        try:
            client.run_until(lambda: all(client.doc.get_model_by_name(n) for n in DEFERRED), 60)
            out["deferred_missing"] = [n for n in DEFERRED if client.doc.get_model_by_name(n) is None]
        finally:
            client.close()
        return out

    out = _in_thread(pull)
    assert out["missing"] == []
    assert out["deferred_sent"] == []  # the first answer is the smaller page
    assert out["deferred_missing"] == []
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
