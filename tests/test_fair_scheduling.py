"""A class on one server (issue 18, N2, N8, N9): study points have a time budget, the
sessions' studies take turns on the shared pool, a cancelled or abandoned study stops its
running points, a session whose browser has gone has its work cancelled, and the Studies
view names a number of points it cannot run instead of running the previous values.

Behaviour, not speed: orders of events, states and messages; the time limits are generous
(a shared, loaded machine) and only there so that a failure does not hang the run.
"""

from __future__ import annotations

import contextlib
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor

import pytest

import rvmodel
from app import compute, studies
from app.dashboard import Dashboard
from app.state import DashboardState

#: Values the dashboard accepts that take minutes per point without a budget (test_cancel.py).
SLOW = dict(slot_clearance_mm=0.2, rotor_inertia_kgm2=1e-9, cylinder_inertia_kgm2=1e-9)


def _study(**params) -> studies.StudyState:
    return studies.StudyState(studies.study_fields(DashboardState), **params)


def _slow_base() -> rvmodel.Parameters:
    return DashboardState().parameters().replace(**SLOW)


def _wait_until(predicate, timeout: float, step: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(step)
    return True


def _finish(s: studies.StudyState, timeout: float) -> bool:
    s.thread.join(timeout)
    finished = not s.thread.is_alive()
    if not finished:  # leave nothing running for the next test
        s.cancel()
        s.thread.join(60)
    return finished


@pytest.fixture(scope="module", autouse=True)
def compiled():
    rvmodel.simulate(rvmodel.Parameters())


# --- N2: every point has a budget ------------------------------------------------------------
def test_a_study_point_over_its_budget_fails_with_the_budget_message(monkeypatch):
    """N2: a point that would run for minutes stops at the study's point budget (here 1 s)."""
    monkeypatch.setattr(studies, "POINT_BUDGET_S", 1.0, raising=False)
    s = _study(param1="speed_rpm", start1=60.0, stop1=70.0, n1=2, param2=studies.NONE)
    assert s.start(_slow_base().replace(inlet_pressure_bar_g=8.0))
    assert _finish(s, 90), "the over-budget points ran on (no time budget)"
    assert s.message == "Done: 2 points, 2 failed."
    assert s.first_error.startswith("RunTimeout: this case needs more than 1 s")
    assert list(s.table["status"]) == ["error", "error"]


def test_sweep_gives_each_point_the_budget():
    """rvmodel.sweep(point_timeout_s=...): in this process too, a point over it is an error row."""
    table = rvmodel.sweep({"speed_rpm": [60.0]}, _slow_base().replace(inlet_pressure_bar_g=8.0),
                          workers=1, point_timeout_s=0.5)  # fmt: skip
    assert table["status"].tolist() == ["error"]
    assert table["error"][0].startswith("RunTimeout: this case needs more than 0.5 s")


# --- N2: a cancelled or abandoned study stops its running points -----------------------------
def test_a_cancelled_study_frees_the_pool_for_another_session(monkeypatch):
    """N2: session A's points run for minutes; A goes away (cancel, as when its page closes):
    its running points stop, and session B's study runs at once instead of waiting for them."""
    monkeypatch.setattr(studies, "POINT_BUDGET_S", 600.0, raising=False)
    a = _study(param1="speed_rpm", start1=60.0, stop1=80.0, n1=6, param2=studies.NONE)
    assert a.start(_slow_base().replace(inlet_pressure_bar_g=8.0))
    time.sleep(8.0)  # A's points are running in every worker (a point takes minutes)
    assert a.done == 0
    a.cancel()
    assert _finish(a, 30)
    b = _study(param1="speed_rpm", start1=200.0, stop1=300.0, n1=2, param2=studies.NONE)
    assert b.start(DashboardState().parameters())
    assert _finish(b, 60), "B's study waited behind A's abandoned points"
    assert b.message == "Done: 2 points, 0 failed."
    pool = studies.fair_pool()
    assert _wait_until(lambda: pool.running() == {}, 10)  # nothing of A's is left in the pool


# --- N8: sessions take turns -----------------------------------------------------------------
def test_a_late_small_study_is_not_queued_behind_a_large_one():
    """N8: the pool was first come, first served: B's 2 points waited for all of A's 40."""
    a = _study(param1="speed_rpm", start1=100.0, stop1=1000.0, n1=40, param2=studies.NONE)
    b = _study(param1="speed_rpm", start1=150.0, stop1=160.0, n1=2, param2=studies.NONE)
    base = DashboardState().parameters()
    assert a.start(base)
    assert _wait_until(lambda: a.done >= 1, 120)
    assert b.start(base.replace(inlet_pressure_bar_g=4.0))
    assert _finish(b, 120)
    a_done_when_b_finished = a.done
    assert _finish(a, 300)
    assert b.message == "Done: 2 points, 0 failed." and a.message == "Done: 40 points, 0 failed."
    assert a_done_when_b_finished < 20, f"A had run {a_done_when_b_finished} of 40 points before B's 2"


def _recording_pool(slots: int):
    """A FairPool over threads whose tasks record when they start and wait for a release."""
    starts: list[str] = []
    lock = threading.Lock()
    gate = threading.Semaphore(0)
    pool = studies.FairPool(slots, lambda flags: ThreadPoolExecutor(slots))

    def task(name):
        with lock:
            starts.append(name)
        gate.acquire(timeout=30)
        return name

    return pool, task, starts, gate


def test_the_fair_pool_takes_sessions_in_turn():
    """N8: a freed worker goes to the session with the fewest points running, in turn."""
    pool, task, starts, gate = _recording_pool(1)
    a, b, c = pool.session("a"), pool.session("b"), pool.session("c")
    fa = [a.submit(task, "a") for _ in range(30)]
    assert _wait_until(lambda: len(starts) == 1, 5)
    fb = [b.submit(task, "b") for _ in range(3)]
    fc = [c.submit(task, "c") for _ in range(3)]
    for k in range(11):
        gate.release()
        assert _wait_until(lambda k=k: len(starts) == 2 + k, 5)
    assert starts == ["a", "b", "c", "a", "b", "c", "a", "b", "c", "a", "a", "a"]
    for _ in range(40):
        gate.release()
    assert [f.result(10) for f in fb + fc] == ["b"] * 3 + ["c"] * 3 and all(f.result(10) == "a" for f in fa)
    pool.shutdown()


def test_a_lone_session_gets_every_worker_and_the_pool_holds_no_queue():
    pool, task, starts, gate = _recording_pool(2)
    a, b = pool.session("a"), pool.session("b")
    fa = [a.submit(task, "a") for _ in range(10)]
    assert _wait_until(lambda: len(starts) == 2, 5)
    assert pool.running() == {"a": 2}
    fb = b.submit(task, "b")
    # nothing waits inside the executor: the next freed worker can still go to b
    assert sum(f.running() for f in [*fa, fb]) == 2 and pool._pool._work_queue.qsize() == 0
    gate.release()
    assert _wait_until(lambda: len(starts) == 3, 5) and starts[2] == "b"
    for _ in range(20):
        gate.release()
    assert fb.result(10) == "b"
    pool.shutdown()


def test_stopping_a_session_drops_its_waiting_tasks_and_flags_its_running_ones():
    pool, task, starts, gate = _recording_pool(2)
    a, b = pool.session("a"), pool.session("b")
    fb = b.submit(task, "b")
    fa = [a.submit(task, "a") for _ in range(5)]
    assert _wait_until(lambda: len(starts) == 2, 5)
    a.stop()
    assert all(f.cancelled() for f in fa if not f.running() and not f.done())
    assert sorted(pool._flags[:]) == [0, 1]  # a's running task is told to stop (in a process pool: its point)
    for _ in range(5):
        gate.release()
    assert fb.result(10) == "b"
    assert _wait_until(lambda: pool.running() == {}, 5)
    assert starts.count("a") == 1
    pool.shutdown()


# --- N2: the browser going away cancels the session's work ---------------------------------
class _Session:
    def __init__(self):
        self.connection_count = 0
        self.milliseconds_since_last_unsubscribe = 0.0
        self.destroyed = False


class _Context:
    def __init__(self):
        self.session = _Session()
        self.id = "test"


class _Doc:
    """A served document as far as watch_connection sees it (its periodic callbacks are run by hand)."""

    def __init__(self):
        self.session_context = _Context()
        self.callbacks = []

    def add_periodic_callback(self, fn, period_ms):
        self.callbacks.append(fn)

    def add_next_tick_callback(self, fn):
        fn()

    def tick(self):
        for fn in self.callbacks:
            fn()


class _Executor:
    def __init__(self):
        self.submitted = []

    def submit(self, *args):
        self.submitted.append(args)
        return Future()


def test_a_session_whose_browser_has_gone_has_its_run_and_study_cancelled():
    doc = _Doc()
    runner = compute.SessionRunner(doc, executor=_Executor())
    db = Dashboard()
    db.studies.serve(doc)
    assert len(doc.callbacks) == 1  # one watch of the document: the runner's and the study's callbacks
    token = runner.token = rvmodel.CancelToken()  # a run in flight
    runner.pending = rvmodel.Parameters()
    state = db.studies.state
    state._cancel = threading.Event()  # a study running
    state.running = True
    session = doc.session_context.session
    doc.tick()  # a page that has not opened its websocket yet: nothing is cancelled
    session.milliseconds_since_last_unsubscribe = 10_000.0
    doc.tick()
    assert not token.cancelled and not state._cancel.is_set()
    session.connection_count = 1
    doc.tick()
    session.connection_count = 0  # the page closed
    session.milliseconds_since_last_unsubscribe = 0.2
    doc.tick()
    assert not token.cancelled  # a grace of DISCONNECT_GRACE_S
    session.milliseconds_since_last_unsubscribe = 1e3 * compute.DISCONNECT_GRACE_S + 1
    doc.tick()
    assert token.cancelled and token.reason == "browser gone" and runner.pending is None
    assert state._cancel.is_set() and state.message.startswith("Cancelled: the page was closed")
    # the cancelled run comes back: the controls' newer values are not run for a page that has gone
    cancelled = Future()
    cancelled.set_exception(rvmodel.RunCancelled("browser gone"))
    runner.busy = True
    runner._apply_held(db.state, db.state.parameters().replace(speed_rpm=999.0), cancelled)
    assert runner.executor.submitted == [] and not runner.busy
    assert not runner.closed  # should the page reconnect, its next change still runs
    runner(db.state)
    assert len(runner.executor.submitted) == 1


# --- N9: a number of points the view cannot run is named, and refused ------------------------
@pytest.mark.parametrize(
    "typed, message",
    [
        (1_000_000, "1000000 points of parameter 1: give 1 to 400"),
        (0, "0 points of parameter 1: give 1 to 400"),
        (-5, "-5 points of parameter 1: give 1 to 400"),
        (None, "give the number of points of parameter 1 (1 to 400)"),
    ],
)
def test_a_number_of_points_out_of_range_is_named_and_refused(typed, message):
    db = Dashboard()
    view = db.studies
    view.state._engine = lambda: {"workers": 1}
    view.state.param.update(n1=2, n2=3)
    widget = view.inputs["n1"]
    with contextlib.suppress(ValueError):  # (the old code: param refused it; the server only logs that)
        widget._process_events({"value": typed})  # what the browser sends when the field is typed in
    assert view.state.n1 == typed  # the value reached the state ...
    assert f"Cannot run this: {message}" in view.status.object  # ... and the page names the problem
    view.run_button.clicks += 1  # "Run study"
    assert not view.state.running and view.state.total == 0  # the previous 2 x 3 did not run
    assert view.state.message == f"Not started: {message}"
    assert f"Not started: {message}" in view.status.object
    widget._process_events({"value": 2})
    assert "Cannot run this" not in view.status.object


def test_an_emptied_range_end_is_named():
    db = Dashboard()
    view = db.studies
    with contextlib.suppress(ValueError):
        view.inputs["stop1"]._process_events({"value": None})
    assert view.state.stop1 is None
    assert "Cannot run this: inlet_pressure_bar_g: give both ends of the range" in view.status.object


# --- the real server: closing the page stops the work (N2) ------------------------------------
@pytest.mark.server
def test_closing_the_pages_stops_their_work_on_the_real_server(tmp_path):
    """N2 on `panel serve app` with Bokeh's default session lifetimes: two sessions start work of
    minutes (a slow single run, a study of slow points), their websockets close, and the
    server's processes (the pool's too) go idle before Bokeh would even discard the sessions."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out_path = tmp_path / "gone.json"
    # in a process of its own: bokeh.client runs event loops of its own
    script = str(root / "scripts" / "class_load.py")
    proc = subprocess.run([sys.executable, script, "--gone-only", "--json", str(out_path)],
                          capture_output=True, text=True, timeout=900, cwd=root)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    gone = json.loads(out_path.read_text())["browser_gone"]
    assert gone["cores_busy_before_close"] > 0.2, gone  # the slow work really ran
    # idle before Bokeh's 15 s session lifetime: the app stopped the work itself
    assert gone["idle_after_s"] is not None and gone["idle_after_s"] < 12, gone


# --- in the browser (N9) ----------------------------------------------------------------------
@pytest.mark.browser
def test_browser_points_out_of_range_are_named_and_not_run(app_server, new_page):
    import re

    from test_browser import open_dashboard

    page, errors = new_page()
    open_dashboard(page, app_server.url)
    page.locator(".bk-tab", has_text="Studies").click()
    box = page.locator(".study-n1 input")
    for typed, shown in (("1000000", "1000000 points of parameter 1: give 1 to 400"),
                         ("-5", "-5 points of parameter 1: give 1 to 400"),
                         ("", "give the number of points of parameter 1 (1 to 400)")):  # fmt: skip
        box.fill(typed)
        box.press("Enter")
        page.get_by_text(f"Cannot run this: {shown}").wait_for(timeout=20_000)
        page.get_by_role("button", name="Run study").click()
        page.get_by_text(f"Not started: {shown}").wait_for(timeout=20_000)
        assert page.locator(".study-progress progress").count() == 0 or not page.locator(".study-progress progress").is_visible()
        assert not page.get_by_text(re.compile(r"^Running \d+ points")).count()
    assert errors == [], errors
