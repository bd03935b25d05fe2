"""The first start of the dashboard from an empty cache (issue 17, "never frozen").

`panel serve app` with a fresh, empty RVMODEL_CACHE: while the model compiles (in its own,
niced process: app/warmup.py) the server answers a second page and a static file at
once, the page shows its controls and the "preparing the model" banner, and the first
plot arrives by itself, without a reload; the run time shown is the run's, not the
compile's. Before app/warmup.py the compile ran on a thread of the server: its first page
came 60 s after the start and other requests timed out meanwhile.

Latency margin: the issue asks for answers within 1 s. A new session's first answer takes
0.25-0.45 s on a quiet machine once the model is ready (the median of 25, app.dashboard
defers the lower plots), 0.3-0.8 s during the compile; on a machine that other work loads
it takes longer, compile or not. So a second page passes if it answers within 1 s, or
within 2 x (+ 0.4 s) of the median of the same request after the model is ready (1 s on a
quiet machine): the compile may not slow a page more than that. A static file must answer
within 1 s (the event loop is free: 0.01-0.1 s measured). The figures are printed. A stalled
server (the old behaviour: the first answer after the whole compile, 60-200 s) fails either
way.

The same test checks what a cold default run compiles in its own process: the server's
compiling child loads the two integrators and the right-hand side from the cache that its two
helper processes fill (rvmodel._aside), and the page shows the same peak as a run here.

Also here: unit tests of the pieces that keep the page from compiling in the server
(rvmodel._jit.plain and its users).
"""

from __future__ import annotations

import json
import os
import re
import signal
import statistics
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `app` is a directory of the repository, not an installed package
    sys.path.insert(0, str(ROOT))
STATIC = "/static/js/bokeh.min.js"
#: Longest wait for the compile to finish and the first plot to show (s): a cold compile
#: takes 20-60 s on a quiet 2-core machine and several times that on a loaded one.
PLOT_TIMEOUT_S = 600
LATENCY_S = 1.0


def _panel_command() -> list[str]:
    script = Path(sys.executable).with_name("panel")
    return [str(script)] if script.exists() else [sys.executable, "-m", "panel"]


@pytest.fixture
def cold_server(tmp_path):
    """`panel serve app` on a free port with an empty cache; yields (url, log path, start time)."""
    cache = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR",)}
    env["RVMODEL_CACHE"] = str(cache)
    log_path = tmp_path / "panel.log"
    log = open(log_path, "w")
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [*_panel_command(), "serve", "app", "--port", "0", "--address", "127.0.0.1", "--log-level", "info"],
        cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
    )  # fmt: skip
    try:
        url = None
        while url is None and time.monotonic() - t0 < 120:
            if proc.poll() is not None:
                raise RuntimeError(f"panel serve exited with {proc.returncode}:\n{log_path.read_text()}")
            m = re.search(r"Bokeh app running at: (http://127\.0\.0\.1:\d+/app)", log_path.read_text())
            url = m.group(1) if m else None
            time.sleep(0.05)
        if url is None:
            raise RuntimeError(f"panel serve did not start:\n{log_path.read_text()}")
        yield url, log_path, t0
    finally:
        try:
            os.killpg(proc.pid, signal.SIGTERM)  # the server and its compiling child
            proc.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        log.close()


def _latency(url: str) -> float:
    t = time.monotonic()
    with urllib.request.urlopen(url, timeout=30) as r:
        r.read()
        assert r.status == 200
    return time.monotonic() - t


_ROWS_JS = """() => {
    const d = window.Bokeh && Bokeh.documents && Bokeh.documents[0];
    const m = d && d.get_model_by_name('torque');
    const c = m && m.data.output_torque_Nm;
    return m ? (c ? c.length : 0) : -1;
}"""


def _shown(page, label: str) -> float:
    """The summary table's value of this run in the row whose label starts with ``label``
    (one row per quantity, its first value; CSS locators pierce the shadow DOM)."""
    for row in page.locator("table.rv-sum tr").all():
        cells = row.locator("td").all_inner_texts()
        if cells and cells[0].startswith(label):
            return float(cells[1])
    raise AssertionError(f"the summary table has no {label!r} row")


def _first_start_record(cache: Path) -> dict:
    """What app.warmup records of the server's compiling child: the functions it compiled itself
    (``compiled_by_the_child``) and what its run gave (``child_run``)."""
    return json.loads((cache / "first-start.json").read_text())


@pytest.mark.server
@pytest.mark.browser
@pytest.mark.slow
@pytest.mark.alone
def test_first_start_from_empty_cache_never_freezes(cold_server, new_page, request):
    url, log_path, t0 = cold_server
    base = url.rsplit("/", 1)[0]
    t_listen = time.monotonic() - t0
    page, errors = new_page()
    page.goto(url, timeout=60_000)
    banner = page.locator("text=Preparing the model")
    banner.first.wait_for(state="visible", timeout=30_000)
    t_page = time.monotonic() - t0
    assert "first start" in banner.first.inner_text()
    assert page.locator(".noUi-handle").count() >= 4  # the controls are there and usable
    assert page.evaluate(_ROWS_JS) in (-1, 0)  # no plot yet: the model is not ready
    # this page's own rest (app.dashboard: Dashboard._fill_deferred) is built before the
    # second sessions are timed, which would otherwise wait behind it
    page.wait_for_function("() => !!Bokeh.documents[0].get_model_by_name('pv')", timeout=60_000)

    during = {"page": [], "static": []}
    progress = []
    while len(during["page"]) < 4:
        during["static"].append(_latency(base + STATIC))
        during["page"].append(_latency(url))  # a second session: its whole page
        progress.append(banner.first.inner_text())
        time.sleep(0.5)
    still_compiling = banner.first.is_visible() and page.evaluate(_ROWS_JS) in (-1, 0)
    assert still_compiling, "the compile ended before the latencies were measured (no test)"
    request.node.share_the_machine()  # the rest need not run alone (tests/conftest.py)
    percents = [int(m.group(1)) for t in progress for m in [re.search(r"(\d+) %", t)] if m]
    assert percents and percents[-1] >= percents[0]  # the progress moves (or holds), never back

    # the first plot arrives in the open page, without a reload
    deadline = time.monotonic() + PLOT_TIMEOUT_S
    while page.evaluate(_ROWS_JS) != 361:
        assert time.monotonic() < deadline, f"no plot after {PLOT_TIMEOUT_S} s:\n{log_path.read_text()[-3000:]}"
        time.sleep(0.25)
    t_plot = time.monotonic() - t0
    page.wait_for_timeout(2500)  # the banner's callback runs once a second
    assert not banner.first.is_visible()
    runtime = _shown(page, "Model run time")
    assert runtime < 0.5 * (t_plot - t_page), "the run time shown includes the compile"
    # a default run starts from the table of periodic states (docs/numerics.md NR-14), without
    # the warm-up: the compiling child compiled neither the warm-up's Rosenbrock integrator nor
    # the BDF one nor the right-hand side; its two helper processes put them in the cache
    # (rvmodel._aside), and it loaded them from there
    record = _first_start_record(log_path.parent / "cache")  # (the cold_server fixture's)
    compiled, child = record["compiled_by_the_child"], record["child_run"]
    for name in ("rvmodel.numerics.rosenbrock.integrate", "rvmodel.numerics.bdf.integrate_bdf",
                 "rvmodel.numerics.kernel.rhs"):  # fmt: skip
        assert name not in compiled, compiled
    assert child["bdf_cache_hits"] == 1  # (the right-hand side on its own is not loaded: only the warm-up calls it)
    assert len(compiled) <= 25, compiled  # 52 when one process compiled all
    import rvmodel  # this process: the model from the suite's own cache

    warm = rvmodel.simulate().summary
    assert child["peak_output_torque_Nm"] == warm["peak_output_torque_Nm"]
    assert child["rhs_evaluations"] == warm["rhs_evaluations"]
    assert _shown(page, "Peak output torque") == round(warm["peak_output_torque_Nm"], 3)

    after = {"page": [_latency(url) for _ in range(3)], "static": [_latency(base + STATIC) for _ in range(3)]}
    print(f"\nfirst start: listening {t_listen:.1f} s, page with banner {t_page:.1f} s, first plot {t_plot:.1f} s "
          f"after start; run time shown {runtime:.2f} s; load {os.getloadavg()[0]:.1f}")  # fmt: skip
    for kind in during:
        ref = statistics.median(after[kind])
        print(f"{kind}: during the compile {[round(x, 2) for x in during[kind]]} s, after {[round(x, 2) for x in after[kind]]} s")
        # a static file: the 1 s of the issue (a few ms when the loop is free); a whole new
        # session's page: its build's own cost grows with the machine's load (see above)
        bound = LATENCY_S if kind == "static" else max(LATENCY_S, 2.0 * ref + 0.4)
        assert max(during[kind]) <= bound, f"{kind} took {max(during[kind]):.2f} s during the compile (bound {bound:.2f} s)"
    assert "Traceback" not in log_path.read_text()
    assert not [e for e in errors if "pageerror" in e], errors


# --- unit tests: nothing the page draws compiles in the server ------------------------------
def test_plain_forms_equal_the_compiled_ones_and_compile_nothing():
    from numba.core import event

    from rvmodel._jit import plain
    from rvmodel.physics import geometry

    theta = np.linspace(0.0, 2 * np.pi, 181)
    args = (theta, 0.029, 0.035)
    compiled = []

    class Listener(event.Listener):
        def on_start(self, ev):
            compiled.append(ev.data["dispatcher"].py_func.__name__)

        def on_end(self, ev):
            pass

    listener = Listener()
    event.register("numba:compile", listener)
    try:
        plain_values = [plain(geometry.vane_length)(*args), plain(geometry.cylinder_angle)(*args),
                        plain(geometry.swept_area_integral)(*args, 0.05)]  # fmt: skip
    finally:
        event.unregister("numba:compile", listener)
    assert compiled == []  # py_func alone would compile trig, _gamma, ... from Python
    jitted = [geometry.vane_length(*args), geometry.cylinder_angle(*args), geometry.swept_area_integral(*args, 0.05)]
    for a, b in zip(plain_values, jitted):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-18)


_NO_COMPILE_ON_PAGE = """
import sys, threading
from numba.core import event
seen = []
class L(event.Listener):
    def on_start(self, ev): seen.append(ev.data["dispatcher"].py_func.__qualname__)
    def on_end(self, ev): pass
event.register("numba:compile", L())
sys.path.insert(0, sys.argv[1])
from app import warmup
warmup.WARMUP._thread = threading.Thread()  # a served app whose model is still being prepared
from app.dashboard import Dashboard
d = Dashboard()
d.template()
print("compiled:", seen)
print("result:", d.state.result)
"""


@pytest.mark.slow
def test_a_page_built_while_the_model_is_prepared_compiles_nothing(tmp_path):
    # before: Parameters() (its dead-volume check) compiled three geometry functions from
    # Python, the section drawing two more, and the page ran the model on the event loop
    env = dict(os.environ, RVMODEL_CACHE=str(tmp_path))
    proc = subprocess.run([sys.executable, "-c", _NO_COMPILE_ON_PAGE, str(ROOT)], env=env, capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "compiled: []" in proc.stdout, proc.stdout
    assert "result: None" in proc.stdout  # not run on the loop: the runner asks for it when served


def test_wait_ready_gates_only_a_served_app_and_honours_cancel():
    import threading

    import rvmodel
    from app import warmup

    w = warmup.Warmup()
    w.wait_ready()  # not started (unit tests, scripts): no gate
    w._thread = threading.Thread()  # started, not ready
    token = rvmodel.CancelToken()
    token.cancel("session closed")
    with pytest.raises(rvmodel.RunCancelled):
        w.wait_ready(token)
    with pytest.raises(rvmodel.RunTimeout):
        w.wait_ready(timeout_s=0.3)
    w._ready.set()
    w.wait_ready()
    st = w.status()
    assert 0.0 <= st["progress"] <= 1.0 and st["expected_s"] > 0
    assert "Preparing the model" in warmup.status_text(dict(st, first_start=True))


def test_an_empty_results_cache_is_still_the_session_simulate():
    # before: ResultCache had __len__ only, so an empty one was falsy and the session state's
    # ``simulate or rvmodel.simulate`` took the unguarded rvmodel.simulate on a first start
    # (seen: a session's run compiling in the server's process beside the compiling child)
    from app.compute import ResultCache
    from app.state import DashboardState

    cache = ResultCache(4)
    assert len(cache) == 0 and bool(cache)
    assert DashboardState(simulate=cache)._simulate is cache


# --- the second compile (rvmodel._aside) ---------------------------------------------------
def test_waiting_for_the_second_compile_honours_stop(monkeypatch):
    from rvmodel import _aside

    class Running:  # a child process that never ends
        def poll(self):
            return None

    monkeypatch.setattr(_aside, "_child", Running())
    monkeypatch.setattr(_aside, "_rhs_child", Running())
    monkeypatch.setattr(_aside.rhs, "overloads", {})  # (as in a process that has not compiled it)
    stop = np.ones(1, dtype=np.int64)
    assert _aside.wait(stop) is False  # returns at once, the processes left to fill the cache
    assert _aside.wait_rhs(stop) is None
    assert _aside._rhs_child is not None  # not waited for: the next wait still waits
    monkeypatch.setattr(_aside, "_child", None)
    monkeypatch.setattr(_aside, "_rhs_child", None)
    assert _aside.wait(stop) is True  # nothing to wait for


def test_the_bdf_child_looks_up_the_rhs_only_after_the_first_child_is_done(tmp_path, monkeypatch):
    """The second child's typing of the BDF loop reaches the right-hand side; numba then looks
    it up in the disk cache before compiling it. That lookup must wait for the first child's
    "done" file (written when its compile ended), or the child would compile a second copy."""
    import threading

    from rvmodel import _aside, _aside_child

    done = tmp_path / "rhs-done"
    looked_up = []

    class Cache:
        def load_overload(self, sig, target_context):
            looked_up.append((sig, done.exists()))
            return None

    monkeypatch.setenv(_aside.RHS_DONE_ENV, str(done))
    monkeypatch.setenv(_aside.RHS_PID_ENV, str(os.getpid()))  # a first child that runs
    monkeypatch.setattr(_aside_child.rhs, "_cache", Cache())
    _aside_child._load_rhs_after_first_child()
    writer = threading.Timer(0.3, done.write_text, args=("",))
    writer.start()
    assert _aside_child.rhs._cache.load_overload("sig", None) is None
    writer.join()
    assert looked_up == [("sig", True)]  # looked up once, and only after the file was there


def test_the_bdf_child_does_not_wait_for_a_first_child_that_died(tmp_path, monkeypatch):
    """A first child that ended without its "done" file (killed, crashed): the second goes on
    at once (and compiles the right-hand side itself), not after WAIT_S."""
    from rvmodel import _aside, _aside_child

    dead = subprocess.Popen([sys.executable, "-c", "import os; os.kill(os.getpid(), 9)"])
    dead.wait()
    assert not _aside.alive(dead.pid)
    zombie = subprocess.Popen([sys.executable, "-c", "pass"])
    while not os.path.exists(f"/proc/{zombie.pid}/stat") or _aside.alive(zombie.pid):
        time.sleep(0.02)  # ends, not reaped: a zombie counts as ended
    looked_up = []

    class Cache:
        def load_overload(self, sig, target_context):
            looked_up.append(sig)

    monkeypatch.setenv(_aside.RHS_DONE_ENV, str(tmp_path / "rhs-done"))
    monkeypatch.setenv(_aside.RHS_PID_ENV, str(dead.pid))
    monkeypatch.setattr(_aside, "WAIT_S", 3600.0)
    monkeypatch.setattr(_aside_child.rhs, "_cache", Cache())
    _aside_child._load_rhs_after_first_child()
    _aside_child.rhs._cache.load_overload("sig", None)
    assert looked_up == ["sig"]
    zombie.wait()


def test_the_first_child_says_it_is_done_also_when_its_compile_fails(tmp_path, monkeypatch):
    from rvmodel import _aside, _aside_child

    done = tmp_path / "rhs-done"

    def fails(sig):
        raise RuntimeError("no compiler")

    monkeypatch.setenv(_aside.RHS_DONE_ENV, str(done))
    monkeypatch.setattr(_aside_child.rhs, "compile", fails)
    with pytest.raises(RuntimeError):
        _aside_child.compile_rhs()
    assert done.exists()  # the second child does not wait for WAIT_S


def test_the_key_cache_indexes_name_functions_that_exist():
    """app.warmup recognises a filled cache by the index files of the model's key functions:
    each pattern must name a module of rvmodel.numerics and a function in it (a renamed
    module once left the pattern matching nothing)."""
    import importlib

    from app.warmup import KEY_INDEXES

    for pattern in KEY_INDEXES:
        module, function = pattern.split("-", 1)[0].split(".")
        mod = importlib.import_module(f"rvmodel.numerics.{module}")
        assert hasattr(mod, function), pattern
