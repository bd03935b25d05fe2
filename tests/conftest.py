"""Shared fixtures and helpers of the test suite.

Model runs (shared by every module of a session, so that a case is simulated once):

- ``simulated``: ``simulated(**changes)`` is ``rvmodel.simulate(Parameters(**changes))``,
  cached for the session by its keyword arguments (``method=`` is passed on to simulate).
- ``prototype``: the default prototype's result (real gas, heat transfer, Fanno leakage,
  motor load, Type-I, 3 bar(g), 240 rpm).

Cost without a clock (``cpu_seconds``, ``assert_linear``): a test guarding against a
complexity blow-up compares this process's CPU time for inputs of size n and 4n; other
processes on the machine do not count in it, and the ratio does not depend on the
machine's speed.

The dashboard without a server: ``FakeDoc`` and the ``dash`` fixture.

For the server and real-browser tests of the dashboard (``app/``):

- ``app_server``: ``panel serve app`` from the repository root on a free loopback port, in
  its own process group (``--num-procs`` workers or a stuck handler die with it).
- ``browser_type_launch_args``: pytest-playwright launches Debian's chromium, since
  ``playwright install`` cannot download a browser here. Without chromium the browser tests
  skip, except under CI=true, where they fail.
- ``new_page``: a page in a fresh browser context that reaches only the loopback host and
  records console errors and page errors.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = os.environ.get("RVMODEL_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]
LOCAL_PREFIXES = ("http://127.0.0.1", "http://localhost", "ws://127.0.0.1", "ws://localhost")


# --- tests that compare latencies run with the other worker paused -----------------------------
def pytest_collection_modifyitems(items):
    """The ``alone`` tests first (the order of the rest kept): the other workers then wait
    for one short unit test to end before such a test starts, not for a browser test of
    15-40 s, and the ``alone`` test (with its minute of compiling) does not end the run last.
    Every worker collects the same order, as pytest-xdist requires."""
    items.sort(key=lambda item: item.get_closest_marker("alone") is None)


@pytest.fixture(autouse=True)
def _machine_share(request, tmp_path_factory):
    """Under pytest-xdist, a test marked ``alone`` runs while no other worker runs a test.

    Such a test compares response times during a compile with those after it, on the same
    machine; the other worker's tests (a model run, a browser page) would load one half and
    not the other. A lock file in the workers' shared temporary folder, taken shared by every
    test and exclusively by an ``alone`` one; a second "gate" lock, held by the ``alone`` test
    while it waits, keeps the other worker from starting new tests meanwhile. In a single
    process (no workers) nothing is locked.

    ``request.node.share_the_machine()`` lets the other workers go on before the ``alone``
    test ends: once it has measured what must be measured alone (the latencies during the
    compile), the rest of it (the wait for the compile's end, the reference latencies after
    it) can share the machine; a reference measured under more load only widens a bound
    that is relative to it.
    """
    request.node.share_the_machine = lambda: None
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        yield
        return
    import fcntl

    root = tmp_path_factory.getbasetemp().parent
    alone = request.node.get_closest_marker("alone") is not None
    with open(root / "rvmodel-tests.gate", "a") as gate, open(root / "rvmodel-tests.share", "a") as share:
        fcntl.flock(gate, fcntl.LOCK_EX)
        fcntl.flock(share, fcntl.LOCK_EX if alone else fcntl.LOCK_SH)
        if alone:
            request.node.share_the_machine = lambda: [fcntl.flock(f, fcntl.LOCK_UN) for f in (share, gate)]
        else:
            fcntl.flock(gate, fcntl.LOCK_UN)
        yield  # the files' closing releases both locks


# --- model runs shared by the session ------------------------------------------------------------
@pytest.fixture(scope="session")
def simulated():
    """simulated(**changes) -> the Result of rvmodel.simulate(Parameters(**changes)), once a session.

    ``method`` (a keyword of simulate, not a field) is passed on to simulate. Tests read the
    results and must not change them.
    """
    import rvmodel

    cache = {}

    def get(**kw):
        key = tuple(sorted(kw.items()))
        if key not in cache:
            method = kw.pop("method", None)
            cache[key] = rvmodel.simulate(rvmodel.Parameters(**kw), **({"method": method} if method else {}))
        return cache[key]

    return get


@pytest.fixture(scope="session")
def prototype(simulated):
    """The default prototype: real gas, heat transfer, Fanno leakage, motor load, Type-I, 3 bar(g), 240 rpm."""
    return simulated()


# --- cost without a clock -------------------------------------------------------------------------
def cpu_seconds(fn, repeat: int = 3) -> float:
    """Least CPU time (s) of this process over ``repeat`` calls of ``fn()`` (the benchmark's
    speed probe measures the same way: rvmodel.bench.least_cpu_seconds)."""
    from rvmodel.bench import least_cpu_seconds

    return least_cpu_seconds(fn, repeat)


def assert_linear(run, make, n: int, repeat: int = 3) -> float:
    """Assert that ``run(make(m))`` costs at most linearly more for m = 4n than for m = n.

    A linear cost gives a CPU-time ratio of about 4 (less where a fixed cost counts), a
    quadratic one 16: the bound 8 lies a factor of two from each. Returns the ratio.
    """
    small, large = make(n), make(4 * n)
    t_small = cpu_seconds(lambda: run(small), repeat)
    t_large = cpu_seconds(lambda: run(large), repeat)
    ratio = t_large / max(t_small, 1e-6)
    assert ratio < 8.0, f"4x the input cost {ratio:.1f}x the CPU time ({t_small:.4f} s -> {t_large:.4f} s): not linear"
    return ratio


def queued_tasks(executor) -> int:
    """Tasks a concurrent.futures executor holds that have neither started nor finished.

    What a cancelled sweep must leave behind: nothing, so that the next one starts at once
    (at most the points already running finish first). A count, where a clock would depend
    on the machine's load.
    """
    fair = getattr(executor, "fair", None)  # app.fairshare.SessionExecutor: the whole shared pool
    if fair is not None:
        waiting = [item[0] for sess in list(fair._sessions) for item in list(sess._waiting)]
        inner = fair._pool
        return sum(not (f.done() or f.running()) for f in waiting) + (queued_tasks(inner) if inner is not None else 0)
    items = getattr(executor, "_pending_work_items", None)  # ProcessPoolExecutor
    if items is not None:
        futures = [w.future for w in list(items.values())]
    else:  # ThreadPoolExecutor
        futures = [w.future for w in list(executor._work_queue.queue) if w is not None]
    return sum(not (f.done() or f.running()) for f in futures)


def wait_for(doc, cond, timeout: float) -> bool:
    """Run a FakeDoc's queued callbacks until ``cond()`` holds; False after ``timeout`` s (a hang guard)."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        doc.run()
        if cond():
            return True
        time.sleep(0.01)
    return False


# --- the dashboard without a server ---------------------------------------------------------------
class FakeDoc:
    """Stands in for a session's document: runs next-tick callbacks when asked."""

    def __init__(self):
        self.callbacks, self.lock = [], threading.Lock()
        self.session_context = None

    def add_next_tick_callback(self, cb):
        with self.lock:
            self.callbacks.append(cb)

    def run(self):
        with self.lock:
            cbs, self.callbacks = self.callbacks, []
        for cb in cbs:
            cb()


@pytest.fixture
def dash():
    """A fresh Dashboard (app/dashboard.py) of its own, without a server."""
    if str(ROOT) not in sys.path:  # `app` is a directory of the repository, not an installed package
        sys.path.insert(0, str(ROOT))
    from app.dashboard import Dashboard

    return Dashboard()


# --- screenshots: into the test's own folder, or docs/ when asked for -----------------------------
#: Folder the browser tests save their screenshots and timings in when set (scripts/screenshots.py
#: sets it to docs/); unset, they go to the test's temporary folder and no tracked file changes.
SCREENSHOTS_ENV = "RVMODEL_SCREENSHOTS"


@pytest.fixture(scope="session")
def screenshot_dir(tmp_path_factory) -> Path:
    """Where the browser tests save screenshots and timings (see SCREENSHOTS_ENV)."""
    chosen = os.environ.get(SCREENSHOTS_ENV)
    path = Path(chosen) if chosen else tmp_path_factory.mktemp("screenshots")
    path.mkdir(parents=True, exist_ok=True)
    return path


#: The README's and the Dockerfile's server options (the websocket limit above the upload limit).
SERVE_OPTIONS = ["--websocket-max-message-size", "67108864"]


class Server:
    def __init__(self, proc: subprocess.Popen, log_path: Path, url: str):
        self.proc, self.log_path, self.url = proc, log_path, url

    @property
    def log(self) -> str:
        return self.log_path.read_text(errors="replace")


def _panel_command() -> list[str]:
    script = Path(sys.executable).with_name("panel")
    return [str(script)] if script.exists() else [sys.executable, "-m", "panel"]


@pytest.fixture(scope="session")
def app_server(tmp_path_factory):
    """`panel serve app --port 0` from the repository root; yields a Server (url, log)."""
    log_path = tmp_path_factory.mktemp("server") / "panel.log"
    log = open(log_path, "w")
    proc = subprocess.Popen(
        [*_panel_command(), "serve", "app", "--port", "0", "--address", "127.0.0.1", *SERVE_OPTIONS],
        cwd=ROOT,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        deadline = time.time() + 60
        url = None
        while time.time() < deadline and url is None:
            if proc.poll() is not None:
                raise RuntimeError(f"panel serve exited with {proc.returncode}:\n{log_path.read_text()}")
            m = re.search(r"Bokeh app running at: (http://127\.0\.0\.1:\d+/app)", log_path.read_text())
            url = m.group(1) if m else None
            time.sleep(0.1)
        if url is None:
            raise RuntimeError(f"panel serve did not start:\n{log_path.read_text()}")
        yield Server(proc, log_path, url)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        log.close()


@pytest.fixture(scope="session")
def browser_type_launch_args(browser_type_launch_args):
    """pytest-playwright hook: launch Debian's chromium."""
    if not (Path(CHROMIUM).exists() or shutil.which(CHROMIUM)):
        msg = f"{CHROMIUM} not found (apt-get install chromium)"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(msg + " — browser tests must run in CI")
        pytest.skip(msg)
    return {**browser_type_launch_args, "executable_path": CHROMIUM, "args": CHROMIUM_ARGS}


class PageErrors(list):
    """Console errors and page errors of one page, without those of blocked outside hosts."""


@pytest.fixture
def new_page(browser):
    """Factory: new_page() -> (page, errors) in a fresh context (own cookies, own session)."""
    contexts = []

    def make(viewport=None):
        ctx = browser.new_context(viewport=viewport or {"width": 1600, "height": 1300}, accept_downloads=True)
        contexts.append(ctx)
        blocked: list[str] = []

        def route(r):
            if r.request.url.startswith(LOCAL_PREFIXES):
                r.continue_()
            else:
                blocked.append(r.request.url)
                r.abort()

        ctx.route("**/*", route)
        page = ctx.new_page()
        errors = PageErrors()
        errors.blocked = blocked
        page.on("pageerror", lambda e: errors.append(f"pageerror: {e}"))

        def console(m):
            # a request we aborted on purpose (fonts from the internet) logs "Failed to load resource"
            if m.type == "error" and not (blocked and m.text.startswith("Failed to load resource")):
                errors.append(f"console: {m.text}")

        page.on("console", console)
        # ... so failures of local requests are caught here instead
        page.on(
            "response",
            lambda r: (
                errors.append(f"HTTP {r.status}: {r.url}")
                if r.status >= 400 and r.url.startswith(LOCAL_PREFIXES)
                else None
            ),
        )
        page.on(
            "requestfailed",
            lambda r: errors.append(f"request failed: {r.url}") if r.url.startswith(LOCAL_PREFIXES) else None,
        )
        return page, errors

    yield make
    for ctx in contexts:
        ctx.close()
