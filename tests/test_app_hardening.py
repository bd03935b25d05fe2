"""The dashboard under hostile input, slow runs and quick key presses (no server, no browser).

No clock decides a test here: a worker's parse is held on an event while the test looks at
the loop, and each slow run's outcome (cancelled, timed out, still running) is recorded and
asserted. The waits' deadlines (``HANG_S``) only turn a hang into a failure; the SLOW case
would run for minutes if nothing stopped it.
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
from test_cancel import SLOW  # noqa: E402

import rvmodel  # noqa: E402
from app.compute import SessionRunner, cached_simulate  # noqa: E402
from app.dashboard import Dashboard  # noqa: E402

GOOD_TRACE = (ROOT / "measured" / "example_trace.csv").read_bytes()
FUZZ = ROOT / "tests" / "data" / "fuzz"
IFRAME = '<iframe srcdoc="<script>parent.alert(document.domain)</script>"></iframe>'
EVIL_NAME = "<details open ontoggle=alert(7)>x.csv"


#: Deadline (s) of a wait: a hang guard, not a measure of speed.
HANG_S = 120.0


def wait(doc, cond, timeout=HANG_S):
    return wait_for(doc, cond, timeout)


def upload(dash, data: bytes, name: str):
    dash.controls.upload.filename = name
    dash.controls.upload.value = data


# --- 1. user text is data, never markup -----------------------------------------------------
@pytest.mark.parametrize("name", ["inject_header.csv", "inject_cell.csv", "inject_markdown.csv"])
def test_upload_message_shows_file_text_escaped(dash, name):
    upload(dash, (FUZZ / name).read_bytes(), name)
    shown = dash.controls.upload_alert.object
    assert dash.controls.upload_alert.visible and dash.controls.upload_alert.alert_type == "danger"
    for raw in ("<iframe", "<script", "<img", "](javascript"):
        assert raw not in shown, shown
    if name == "inject_header.csv":
        assert "&lt;iframe" in shown


def test_upload_message_shows_the_file_name_escaped(dash):
    upload(dash, GOOD_TRACE, EVIL_NAME)
    shown = dash.controls.upload_alert.object
    assert "<details" not in shown and "&lt;details open ontoggle=alert\\(7\\)&gt;x.csv" in shown


def test_model_error_text_is_escaped_in_the_alert(dash):
    dash.state.fail(RuntimeError(IFRAME))
    assert "<iframe" not in dash.controls.error_alert.object
    assert "&lt;iframe" in dash.controls.error_alert.object


def test_csv_has_no_header_lines_for_user_text(dash):
    # the CSVs are plain now (one header row): the trace's file name goes into no file
    name = 'rig,=HYPERLINK("http://evil.example","x")\n=1+1,+2,-3,@SUM(A1)\u2028x.csv'
    upload(dash, GOOD_TRACE, name)
    text = dash.torque.csv()
    assert text.startswith("crank_angle_deg,") and "HYPERLINK" not in text


# --- 2. uploads are bounded, off the event loop, drawn thinned --------------------------------
def test_big_trace_is_thinned_for_drawing_and_kept_whole_for_export(dash):
    n = 100_000
    data = ("crank_angle_deg,torque_Nm,speed_rpm\n" + "".join(f"{i * 360 / n},{i % 13},{240 + i % 5}\n"
                                                             for i in range(n))).encode()  # fmt: skip
    upload(dash, data, "big.csv")
    assert dash.state.trace is not None and len(dash.state.trace) == n
    assert 1000 < len(dash.torque.trace_source.data["torque_Nm"]) <= 5000
    assert 1000 < len(dash.speeds.trace_source.data["speed_rpm"]) <= 5000
    exported = dash.torque.frame()
    assert exported["trace_torque_Nm"].notna().sum() == n


def test_oversized_upload_is_refused_with_a_message(dash):
    upload(dash, b"crank_angle_deg,torque_Nm\n" + b"0,1\n" * (2 * 2**20), "huge.csv")
    assert "larger than the 5 MB limit" in dash.controls.upload_alert.object
    assert dash.state.trace is None


def test_served_upload_is_parsed_on_a_worker_thread(dash, monkeypatch):
    from rvmodel.io import measured

    threads = []
    real = measured.load_trace
    release = threading.Event()
    main = threading.current_thread()

    def spy(data):
        threads.append(threading.current_thread().name)
        if threading.current_thread() is not main:
            release.wait(HANG_S)  # the parse is held until the test has looked at the loop
        return real(data)

    monkeypatch.setattr(measured, "load_trace", spy)
    doc = FakeDoc()
    dash.state.runner = SessionRunner(doc)
    upload(dash, GOOD_TRACE, "example_trace.csv")
    doc.run()
    # the upload handler returned while the parse was still held: the loop is not blocked
    assert dash.state.trace is None
    release.set()
    assert wait(doc, lambda: dash.state.trace is not None)
    assert threads and threads[0] != threading.current_thread().name
    assert dash.controls.upload_alert.alert_type == "success"


def test_the_same_file_uploaded_again_is_read_again(dash):
    # on the old main: silently ignored (the widget's value did not change)
    upload(dash, GOOD_TRACE, "example_trace.csv")
    assert dash.state.trace is not None
    dash.controls.clear_trace.clicks += 1
    assert dash.state.trace is None
    upload(dash, GOOD_TRACE, "example_trace.csv")
    assert dash.state.trace is not None


# --- 3. runs have a budget and an owner -------------------------------------------------------
def _slow_state(dash, budget_s):
    doc = FakeDoc()
    runner = SessionRunner(doc, budget_s=budget_s)
    dash.state.runner = runner
    return doc, runner


def _recorded(dash):
    """Record each run's outcome in a list: (inlet bar(g), 'ok' or the exception's class name)."""
    outcomes = []
    real = dash.state.run

    def run(p, **kw):
        try:
            res = real(p, **kw)
        except Exception as exc:
            outcomes.append((p.inlet_pressure_bar_g, type(exc).__name__))
            raise
        outcomes.append((p.inlet_pressure_bar_g, "ok"))
        return res

    dash.state.run = run
    return outcomes


def test_over_budget_run_stops_with_a_clear_message(dash):
    doc, runner = _slow_state(dash, 1.0)
    outcomes = _recorded(dash)
    dash.state.param.update(**SLOW)
    assert wait(doc, lambda: not dash.state.computing)
    assert outcomes == [(SLOW["inlet_pressure_bar_g"], "RunTimeout")]  # stopped by its budget
    assert "needs more than 1 s" in dash.state.error
    assert dash.state.result.params.slot_clearance_mm == 0.0  # the last good run stays


def test_closing_the_session_cancels_its_run(dash):
    doc, runner = _slow_state(dash, 60.0)
    outcomes = _recorded(dash)
    dash.state.param.update(**SLOW)
    time.sleep(0.5)
    token = runner.token
    runner.close()
    assert token.cancelled and token.reason == "session closed"
    # the worker is free again: the slow run (minutes if not stopped) ended cancelled, and a
    # fresh run on the same pool completes
    assert wait(doc, lambda: outcomes)
    assert outcomes == [(SLOW["inlet_pressure_bar_g"], "RunCancelled")]
    p = rvmodel.Parameters(inlet_pressure_bar_g=2.9)
    f = runner.executor.submit(cached_simulate, p)
    assert f.result(timeout=HANG_S).params == p


def test_a_newer_request_supersedes_a_slow_run(dash):
    doc, runner = _slow_state(dash, 60.0)
    outcomes = _recorded(dash)
    dash.state.param.update(**SLOW)
    time.sleep(0.6)  # longer than SUPERSEDE_AFTER_S (0.3 s): the slow run may be cancelled
    dash.state.param.update(slot_clearance_mm=0.0, rotor_inertia_kgm2=2.6e-4, cylinder_inertia_kgm2=3e-3,
                            speed_rpm=240.0, inlet_pressure_bar_g=2.95)  # fmt: skip
    assert wait(doc, lambda: not dash.state.computing)
    # the slow run was cancelled for the newer request (not run to its 60 s budget)
    assert outcomes == [(SLOW["inlet_pressure_bar_g"], "RunCancelled"), (2.95, "ok")]
    assert dash.state.error == ""
    assert dash.state.result.params.inlet_pressure_bar_g == 2.95


def test_two_slow_sessions_do_not_starve_a_third():
    # on the old main: two such sessions filled both workers; a third waited for minutes
    sessions, slow_outcomes = [], []
    for _ in range(2):
        d = Dashboard()
        doc, runner = _slow_state(d, 30.0)
        slow_outcomes.append(_recorded(d))
        d.state.param.update(**SLOW)
        sessions.append((d, doc, runner))
    time.sleep(0.5)
    third = Dashboard()
    doc3, _ = _slow_state(third, 30.0)
    third.state.inlet_pressure_bar_g = 2.85
    assert wait(doc3, lambda: not third.state.computing)
    # the third session's run ended while both slow runs were still going (30 s budget each):
    # it did not wait for a worker they held
    assert slow_outcomes == [[], []]
    assert third.state.result.params.inlet_pressure_bar_g == 2.85
    for _, _, runner in sessions:
        runner.close()


# --- 6. the last value wins -------------------------------------------------------------------
def test_a_late_release_event_does_not_take_the_slider_back(dash):
    # quick key presses: the browser's value has moved on to 254 when the release event of
    # an earlier press (251) arrives; on the old main the state went back to 251 and the
    # server pushed 251 to the slider
    w = dash.controls.widgets["speed_rpm"]
    w._process_events({"value": 254.0})
    w._process_events({"value_throttled": 251.0})
    assert w.value == 254.0
    assert dash.state.speed_rpm == 254.0
    assert dash.state.result.params.speed_rpm == 254.0


def test_runner_ends_on_the_final_value_after_many_quick_changes(dash):
    doc = FakeDoc()
    dash.state.runner = SessionRunner(doc)
    w = dash.controls.widgets["speed_rpm"]
    for v in range(241, 255):
        w._process_events({"value": float(v), "value_throttled": float(v)})
    assert wait(doc, lambda: not dash.state.computing, 30)
    assert w.value == 254.0 and dash.state.result.params.speed_rpm == 254.0


# --- 7. a cleared number field ----------------------------------------------------------------
def test_a_cleared_number_field_is_restored_with_a_message(dash):
    # on the old main: NaN in the field and a traceback in the log
    w = dash.controls.advanced_widgets["inlet_area_mm2"]
    before = w.value
    w.value = None
    assert w.value == before
    assert dash.state.inlet_area_mm2 == before
    assert "needs a value" in dash.state.error
