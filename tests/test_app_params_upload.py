"""The dashboard's "Load parameter file" under hostile files (issue 18: N1, N7, N10).

Parsed off the event loop in a served session; every bad file's one-line message replaces
the previous one. No server, no browser; no wall-clock assertion.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from conftest import FakeDoc, wait_for  # noqa: E402

import rvmodel  # noqa: E402
from app import state as app_state  # noqa: E402
from app.compute import SessionRunner  # noqa: E402
from app.dashboard import Dashboard  # noqa: E402
from rvmodel.io import paramfile  # noqa: E402

BAD = {
    "range": (b"speed_rpm = 120\nmotor_a1 = 4\n", ":2:"),
    "nested": (b"speed_rpm = 120\nx = " + b"[" * 1000 + b"]" * 1000 + b"\n", ":2: arrays or inline tables nested"),
    "inline": (b"x = " + b"{a=" * 1000 + b"1" + b"}" * 1000 + b"\n", ":1: arrays or inline tables nested"),
    "bigint": (b"\n\nspeed_rpm = " + b"9" * 400 + b"\n", ":3: a number of 400 digits"),
    "dotted": (b".".join([b"a"] * 2000) + b" = 1\n", ":1: a dotted key of more than"),
    "long key": (b"k" * 100_000 + b" = 1\n", "larger than"),
}


def wait(doc, cond, timeout=60.0):
    return wait_for(doc, cond, timeout)


@pytest.fixture
def dash():
    return Dashboard()


def upload(dash, data: bytes, name: str):
    dash.controls.params_upload.filename = name
    dash.controls.params_upload.value = data


@pytest.mark.parametrize("kind", list(BAD))
def test_every_bad_file_replaces_the_previous_message(dash, kind):
    """Seen failing on the old code for nested/inline/bigint: RecursionError/OverflowError in the
    callback and the previous file's message kept; for "dotted" and "long key", a message
    repeating the key (up to 1 MB)."""
    upload(dash, b"speed_rpm = 120\n", "good.toml")
    assert dash.state.params_ok and "good.toml: loaded" in dash.state.params_message
    data, expected = BAD[kind]
    upload(dash, data, f"{kind}.toml")
    msg = dash.state.params_message
    assert not dash.state.params_ok and msg.startswith(f"Not loaded: {kind}.toml"), msg
    assert expected in msg and "\n" not in msg and len(msg) < 400, msg
    assert dash.controls.params_text.object == msg


def test_the_same_bad_file_again_shows_its_message_again(dash):
    data, _ = BAD["nested"]
    upload(dash, data, "n.toml")
    first = dash.state.params_message
    upload(dash, b"speed_rpm = 120\n", "good.toml")
    upload(dash, data, "n.toml")
    assert dash.state.params_message == first


def test_an_unexpected_error_is_still_one_message(dash, monkeypatch):
    def boom(*a, **k):
        raise KeyError("bug")

    monkeypatch.setattr(paramfile, "loads", boom)
    upload(dash, b"speed_rpm = 120\n", "x.toml")
    assert not dash.state.params_ok and dash.state.params_message == "Not loaded: x.toml: KeyError"


def test_served_parameter_file_is_parsed_off_the_event_loop(dash, monkeypatch):
    """Seen failing on the old code: parsed in the upload's callback, on the event loop."""
    threads, release = [], threading.Event()
    real = app_state.parse_params

    def spy(data, name):
        threads.append(threading.current_thread().name)
        release.wait(30)  # the loop must be free while this runs
        return real(data, name)

    monkeypatch.setattr(app_state, "parse_params", spy)
    monkeypatch.setattr(sys.modules["app.dashboard"], "parse_params", spy)
    doc = FakeDoc()
    dash.state.runner = SessionRunner(doc)
    upload(dash, b"speed_rpm = 150\n", "fit.toml")  # returns while the parse waits
    assert "reading fit.toml" in dash.state.params_message
    release.set()
    assert wait(doc, lambda: dash.state.params_ok and "fit.toml: loaded" in dash.state.params_message)
    assert threads and threads[0] != threading.current_thread().name
    assert dash.state.speed_rpm == 150.0


def test_a_newer_upload_supersedes_a_slower_one(dash, monkeypatch):
    gate = threading.Event()
    real = app_state.parse_params

    def slow_first(data, name):
        if name == "slow.toml":
            gate.wait(30)
        return real(data, name)

    monkeypatch.setattr(sys.modules["app.dashboard"], "parse_params", slow_first)
    doc = FakeDoc()
    dash.state.runner = SessionRunner(doc)
    upload(dash, b"speed_rpm = 150\n", "slow.toml")
    upload(dash, b"speed_rpm = 160\n", "fast.toml")
    assert wait(doc, lambda: "fast.toml: loaded" in dash.state.params_message)
    gate.set()
    time.sleep(0.2)
    doc.run()
    assert "fast.toml: loaded" in dash.state.params_message and dash.state.speed_rpm == 160.0


def test_load_params_keeps_its_contract():
    st = app_state.DashboardState()
    assert not st.load_params(BAD["bigint"][0], "b.toml")
    assert ":3: a number of 400 digits" in st.params_message
    assert st.speed_rpm == rvmodel.Parameters().speed_rpm
