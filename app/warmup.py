"""Preparing the model without stalling the server (the first start after an install or an update).

rvmodel's kernels are compiled by numba on their first call and kept in its disk cache.
Compiling holds the interpreter for most of its 20-60 s, so a server that compiled in its
own process would answer no page, not even a static file, meanwhile. Here the compilation
runs in a **separate process** at a lower CPU priority (this file run as a script: one
default ``rvmodel.simulate``, which fills the cache), started with the server
(:mod:`app.server_lifecycle`). The server meanwhile serves every page at once, with a
"preparing the model" banner and a progress bar (:func:`status_panel`); model runs that
sessions request wait on a worker thread (:func:`wait_ready`, called by :mod:`app.compute`)
until the cache is filled and loaded, so the first plot appears by itself. The server then
loads the compiled code from the cache with one throw-away run before it says "ready", so
no session's reported run time includes the loading.

Where the child cannot run (it fails, or there is no disk cache to fill) the server
compiles in its own process as before, and says so in the log.
"""

from __future__ import annotations

import atexit
import collections
import json
import logging
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

log = logging.getLogger(__name__)

#: Expected duration of a first start (s) when no earlier one was recorded: a cold default
#: ``rvmodel.simulate`` measured on an idle 2-core machine (docs/first-start.md), rounded up.
EXPECTED_S = 20.0
#: CPU niceness of the compiling process (and of the two it starts, rvmodel._aside): the
#: server's own threads come first. Against a niceness-0 server on a shared core, Linux gives
#: a niceness-10 process about a tenth of the core (a quarter at 5). A new session's page
#: during a first start on two cores (tests/test_first_start.py, four pages a run): 0.81-1.36 s
#: at 5 (two runs), 0.61-1.19 s at 10 (three runs), the first plot after 25-33 s either way.
#: The cost is on a machine that other full-priority work keeps busy: the compile takes longer.
CHILD_NICENESS = 10
#: Longest wait for the compiling process (s); after it the server compiles itself.
CHILD_TIMEOUT_S = 900.0
#: Progress (0..1) at the end of each large piece of the compilation (from the per-function
#: compile costs in docs/first-start.md). A default run starts from the table of periodic
#: states: the child compiles none of these itself (two processes of its own compile the
#: right-hand side and the BDF integrator into the cache, rvmodel._aside, and the child then
#: loads them), so its progress follows the expected time; they are seen only where the
#: child compiles everything itself.
MILESTONES = {
    "rvmodel.numerics.kernel.rhs": 0.25,
    "rvmodel.numerics.rosenbrock.integrate": 0.75,
    "rvmodel.numerics.bdf.integrate_bdf": 0.93,
}
#: File, beside the compiled code, saying that a child filled this cache (and how long it took).
MARKER = "first-start.json"

#: How often a page's banner looks at the progress (ms).
UPDATE_MS = 1000

WAITING, COMPILING, LOADING, READY, FAILED = "waiting", "compiling", "loading", "ready", "failed"


class Warmup:
    """The state of the model's preparation in this server process (one instance: WARMUP)."""

    def __init__(self):
        self.state = WAITING
        self.started = time.monotonic()
        self.expected_s = EXPECTED_S
        self.milestone = 0.0
        self.message = ""
        self.first_start = False
        self.timeline: dict[str, float] = {}
        self._ready = threading.Event()
        self._then = None
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    # --- what sessions see ---------------------------------------------------------------
    @property
    def active(self) -> bool:
        """True once :meth:`start` was called (a served app); unit tests never gate."""
        return self._thread is not None

    def ready(self) -> bool:
        return not self.active or self._ready.is_set()

    def status(self) -> dict:
        """{state, first_start, elapsed_s, expected_s, progress (0..1), message}."""
        elapsed = time.monotonic() - self.started
        if self.state in (READY, FAILED):
            progress = 1.0
        else:  # the last milestone passed, and the time since, up to just below the next one
            nxt = min((m for m in [*MILESTONES.values(), 1.0] if m > self.milestone), default=1.0)
            progress = max(self.milestone, min(nxt - 0.02, elapsed / max(self.expected_s, 1.0)))
        return dict(state=self.state, first_start=self.first_start, elapsed_s=elapsed,
                    expected_s=self.expected_s, progress=progress, message=self.message)  # fmt: skip

    def wait_ready(self, cancel=None, timeout_s: float | None = None) -> None:
        """Block (a worker thread, never the event loop) until the model is ready.

        Returns at once outside a served app. ``cancel``: an rvmodel.CancelToken; if it is
        cancelled meanwhile (the session closed, a newer request) RunCancelled is raised.
        """
        if self.ready():
            return
        import rvmodel

        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not self._ready.wait(0.2):
            if cancel is not None and cancel.cancelled:
                raise rvmodel.RunCancelled("cancelled while the model was being prepared")
            if deadline is not None and time.monotonic() > deadline:
                raise rvmodel.RunTimeout(f"the model was not ready within {timeout_s:g} s", timeout_s)

    # --- the server side -----------------------------------------------------------------
    def start(self, then=None) -> None:
        """Start preparing the model (once per process); ``then()`` runs once it is ready
        (the server passes :func:`app.compute.warm_up`, which caches the default point:
        given by the caller, so that this module does not import the one that waits on it).

        With a filled cache the compiled code is loaded at once, before the server answers
        its first request (1-3 s, as before this module; the loading releases the
        interpreter for all but ~40 ms at a time, measured); otherwise a daemon thread
        runs the compiling child and the server answers meanwhile.
        """
        with self._lock:
            if self._thread is not None:
                return
            self.started = time.monotonic()
            self._then = then
            self._thread = threading.Thread(target=self._run, name="rvmodel-warm-up", daemon=True)
            if _cache_is_filled():
                self.state = LOADING
                self._run(cached_default_in_thread=True)
            else:
                self._thread.start()

    def _mark(self, what: str) -> None:
        self.timeline[what] = round(time.monotonic() - self.started, 2)
        log.info("model preparation: %s after %.1f s", what, self.timeline[what])

    def _run(self, cached_default_in_thread: bool = False) -> None:
        try:
            from rvmodel import _jit

            if self.state == LOADING:
                pass
            elif _jit.CACHE_DIR is None:
                self.message = "no disk cache: compiling in the server process"
                log.warning("rvmodel has no usable disk cache; the server compiles the model itself")
                self.first_start = True
                self.state = COMPILING
            else:
                self.first_start = True
                self.expected_s = _recorded_seconds(Path(_jit.CACHE_BASE)) or EXPECTED_S
                self.state = COMPILING
                if self._fill_cache(_jit.CACHE_BASE):
                    self.state = LOADING
                else:
                    self.message = "the compiling process failed: compiling in the server process"
                    log.warning("the model's compiling process failed; the server compiles the model itself")
            self._load()
        except Exception as exc:  # the sessions' own runs will report the error
            log.exception("preparing the model failed")
            self.message = f"{type(exc).__name__}: {exc}"
            self.state = FAILED
        finally:
            self._ready.set()
        if self.state == READY:
            if cached_default_in_thread:
                threading.Thread(target=self._cache_default, name="rvmodel-default", daemon=True).start()
            else:
                self._cache_default()

    def _cache_default(self) -> None:
        if self._then is not None:
            self._then()  # the default operating point, into the results cache (a plain run now)
            self._mark("default point cached")

    def _fill_cache(self, cache_base: str) -> bool:
        """Run the compiling child (niced) and follow its progress; True if it succeeded."""
        env = dict(os.environ, RVMODEL_CACHE=cache_base)  # the same folder, even a mkdtemp one
        env.pop("NUMBA_CACHE_DIR", None)
        t0 = time.monotonic()
        proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--child"],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,  # one pipe, read to its end: the child never blocks on it
            text=True,
        )
        killer = threading.Timer(CHILD_TIMEOUT_S, proc.kill)
        killer.daemon = True
        killer.start()
        atexit.register(_kill, proc)  # the server stops: so does its compile
        other = collections.deque(maxlen=30)  # the child's last other lines (an error's traceback)
        compiled = []  # what the child compiled itself (not what it loaded from the cache)
        run = {}  # and what its run gave (the child's last line)
        try:
            for line in proc.stdout:
                kind, _, name = line.strip().partition(" ")
                if kind == "run":
                    run = json.loads(name)
                elif kind == "end":
                    compiled.append(name)
                    if name in MILESTONES:
                        self.milestone = max(self.milestone, MILESTONES[name])
                        self._mark(f"compiled {name}")
                else:
                    other.append(line.rstrip())
            code = proc.wait()
        finally:
            killer.cancel()
            atexit.unregister(_kill)
        if code != 0:
            log.warning("compiling process exited with %s: %s", code, "\n".join(other))
            return False
        self._mark("cache filled")
        _record_seconds(Path(cache_base), time.monotonic() - t0, compiled, run)
        return True

    def _load(self) -> None:
        """Load the compiled code into this process with one throw-away run (not cached)."""
        import rvmodel

        if self.state == LOADING:
            self.milestone = max(self.milestone, MILESTONES["rvmodel.numerics.bdf.integrate_bdf"])
        rvmodel.simulate(rvmodel.Parameters())
        self._mark("model loaded")
        self.state = READY


#: The compiled functions a default run needs most (their numba index files, by name).
KEY_INDEXES = ("kernel.rhs-*.nbi", "rosenbrock.integrate-*.nbi", "bdf.integrate_bdf-*.nbi")


def _cache_is_filled() -> bool:
    """Whether the compiled-code cache holds the model already: a child filled it (MARKER),
    or earlier runs did (the key functions' index files are there)."""
    from rvmodel import _jit

    if not _jit.CACHE_DIR:
        return False
    folder = Path(_jit.CACHE_DIR)
    return (folder / MARKER).is_file() or all(any(folder.rglob(pattern)) for pattern in KEY_INDEXES)


def _kill(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()


def _recorded_seconds(base: Path) -> float | None:
    try:
        value = float(json.loads((base / MARKER).read_text())["seconds"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return value if 1.0 <= value <= 3600.0 else None


def _record_seconds(base: Path, seconds: float, compiled: list[str], run: dict) -> None:
    """How long filling the cache took: in the cache folder (this build is warm now) and in
    its parent (the next first start, after an update, expects about as long). Beside it, the
    functions the compiling process compiled itself, in order (the rest it loaded from what
    its two helper processes, rvmodel._aside, put in the cache), and what its run gave."""
    from rvmodel import _jit

    text = json.dumps({"seconds": round(seconds, 1), "compiled_by_the_child": compiled, "child_run": run})
    for folder in (Path(_jit.CACHE_DIR), base):
        try:
            (folder / MARKER).write_text(text)
        except OSError:
            pass


#: The one state of this process (module level on purpose: shared by all sessions, holds no session object).
WARMUP = Warmup()
start = WARMUP.start
ready = WARMUP.ready
status = WARMUP.status
wait_ready = WARMUP.wait_ready


def status_text(st: dict) -> str:
    """The banner's line for a status (plain text)."""
    if st["state"] == FAILED:
        return f"The model could not be prepared: {st['message']}"
    what = "first start" if st["first_start"] else "loading the compiled model"
    about = f", about {st['expected_s']:.0f} s" if st["first_start"] else ""
    return (
        f"Preparing the model ({what}{about}): {100 * st['progress']:.0f} %. "
        "The controls work now; the plots appear by themselves when it is ready."
    )


def status_panel():
    """One session's banner: shown while the model is being prepared, hidden once it is ready.

    Updated every UPDATE_MS by a periodic callback of the session (on its own event loop);
    the callback stops when the model is ready.
    """
    import panel as pn

    st = status()
    text = pn.pane.Alert(status_text(st), alert_type="info", name="model_status", margin=(5, 10))
    bar = pn.indicators.Progress(value=int(100 * st["progress"]), max=100, sizing_mode="stretch_width",
                                 bar_color="info", margin=(0, 10, 5, 10))  # fmt: skip
    box = pn.Column(text, bar, visible=not ready(), sizing_mode="stretch_width", name="model_preparing")
    if ready():
        return box
    holder = {}

    def update():
        # only what changed is sent: every change costs the server's event loop a document
        # patch, and a class of sessions polls at once (the text changes with the percent)
        s = status()
        line = status_text(s)
        if text.object != line:
            text.object = line
            bar.value = int(100 * s["progress"])
        if s["state"] == FAILED and text.alert_type != "danger":
            text.alert_type = "danger"
        if s["state"] == READY:
            box.visible = False
        if ready() and "cb" in holder:
            holder.pop("cb").stop()

    doc = pn.state.curdoc
    if doc is not None and doc.session_context is not None:
        holder["cb"] = pn.state.add_periodic_callback(update, period=UPDATE_MS)
    return box


# --- the compiling child ---------------------------------------------------------------------
def _child() -> int:
    """Fill the disk cache: one default run (what a first page needs), reporting the end of
    each compiled function as ``end <module.function>`` on standard output. It runs at a
    lower CPU priority (CHILD_NICENESS) than the server."""
    try:
        os.nice(CHILD_NICENESS)
    except (OSError, AttributeError):
        pass
    from numba.core import event

    class Listener(event.Listener):
        def on_start(self, ev):
            pass

        def on_end(self, ev):
            f = ev.data["dispatcher"].py_func
            print(f"end {f.__module__}.{f.__qualname__}", flush=True)

    event.register("numba:compile", Listener())
    import rvmodel
    from rvmodel.numerics import bdf

    r = rvmodel.simulate(rvmodel.Parameters())
    # what the run gave, and whether it loaded the BDF loop from the cache (it did not compile it)
    print("run " + json.dumps({"peak_output_torque_Nm": r.summary["peak_output_torque_Nm"],
                               "rhs_evaluations": r.summary["rhs_evaluations"],
                               "bdf_cache_hits": sum(bdf.integrate_bdf.stats.cache_hits.values())}), flush=True)  # fmt: skip
    return 0


if __name__ == "__main__" and sys.argv[1:] == ["--child"]:
    sys.exit(_child())
