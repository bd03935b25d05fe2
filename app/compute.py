"""Running rvmodel for the dashboard: a bounded result cache and an off-loop runner.

The cache is per server process and shared by the sessions (results are immutable); it keys
on the whole :class:`rvmodel.Parameters` record. The runner keeps the Tornado event loop
free while the model runs or an upload is parsed, so the computing indicator shows and other
sessions keep being served; only the newest request of a session is applied.

Every run has an owner and a budget: it runs with ``timeout_s = RUN_BUDGET_S`` (20 s, or
``$RVMODEL_RUN_BUDGET_S``) and a :class:`rvmodel.CancelToken` that the session cancels when
it ends or when a newer request supersedes a slow run. The pool of worker threads is
bounded (``$RVMODEL_WORKERS``, default 4) and a session has at most one run in it at a
time, so one session can never take all workers. The sessions' runs are thus served in
turn (first come, first served, one each), apart from the studies' points, which run in a
pool of their own (:mod:`app.fairshare`) at a lower priority.

A session whose browser has gone (the page closed, the network lost) has its work
cancelled within seconds (:func:`watch_connection`), not when the server discards the
session (15-30 s later with Bokeh's defaults).
"""

from __future__ import annotations

import contextlib
import logging
import os
import threading
import time
import weakref
from collections import OrderedDict
from concurrent.futures import Future, ThreadPoolExecutor
from functools import partial

import rvmodel
from rvmodel.io import measured

from . import warmup

log = logging.getLogger(__name__)

#: Results kept per process (a result is ~60 kB: 361 rows x 16 columns).
CACHE_ITEMS = 128
#: Time budget of one model run in the dashboard, s.
RUN_BUDGET_S = float(os.environ.get("RVMODEL_RUN_BUDGET_S", "20"))
#: Worker threads of the process (the model releases the GIL, so they run in parallel).
WORKERS = int(os.environ.get("RVMODEL_WORKERS", "4"))
#: A superseded run younger than this (s) is left to finish (cancelling it saves nothing).
SUPERSEDE_AFTER_S = 0.3

# Module level on purpose: shared by all sessions of the process, holds no session object.
_EXECUTOR = ThreadPoolExecutor(max_workers=WORKERS, thread_name_prefix="rvmodel")


class ResultCache:
    """A bounded, thread-safe LRU of results by parameter set (exceptions are not cached)."""

    def __init__(self, max_items: int):
        self.max_items = max_items
        self._items: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def __call__(self, p: rvmodel.Parameters, timeout_s=None, cancel=None):
        with self._lock:
            if p in self._items:
                self._items.move_to_end(p)
                return self._items[p]
        # on a server's first start: wait (on this worker thread) for the compiled model, so
        # that the run neither compiles in the server's process nor counts the wait in its time
        warmup.wait_ready(cancel)
        res = rvmodel.simulate(p, timeout_s=timeout_s, cancel=cancel)
        with self._lock:
            self._items[p] = res
            while len(self._items) > self.max_items:
                self._items.popitem(last=False)
        return res

    def __len__(self):
        return len(self._items)

    def __bool__(self):
        # an empty cache is still the function to call: without this, ``simulate or
        # rvmodel.simulate`` (app.state) took the uncached, unguarded path while the cache
        # was empty, i.e. on a first start, and compiled in the server's process
        return True

    def clear(self):
        with self._lock:
            self._items.clear()


#: rvmodel.simulate with a bounded per-process cache.
cached_simulate = ResultCache(CACHE_ITEMS)


class SessionRunner:
    """Run a state's model updates on a worker thread and apply them on the session's loop.

    Installed as ``state.runner`` by the app when it is served. ``doc`` is the session's
    Bokeh document; ``add_next_tick_callback`` is the thread-safe way back onto its loop.
    One run per session is in flight at a time: requests made meanwhile (a slider being
    dragged) collapse into the newest one, which runs next, so results arrive in order and
    the plots follow the drag without a queue of stale runs. A run in flight for longer
    than SUPERSEDE_AFTER_S is cancelled when a newer request comes (it would only delay it);
    :meth:`close` (the session ended) cancels it and drops what is pending.
    """

    def __init__(self, doc, budget_s: float | None = None, executor: ThreadPoolExecutor | None = None):
        self.doc = doc
        watch_connection(doc, self.suspend)
        self.budget_s = RUN_BUDGET_S if budget_s is None else budget_s
        self.executor = executor or _EXECUTOR
        self.busy = False
        self.closed = False
        self.suspended = False  # the browser has gone: start nothing until it asks again
        self.pending: rvmodel.Parameters | None = None
        self.token: rvmodel.CancelToken | None = None
        self.started = 0.0
        self.upload_seq = 0

    def __call__(self, state) -> None:
        try:
            p = state.parameters()
        except ValueError as exc:
            state.fail(exc)
            return
        if self.closed:
            return
        self.suspended = False
        state.computing = True
        if self.busy:
            self.pending = p
            if self.token is not None and time.monotonic() - self.started > SUPERSEDE_AFTER_S:
                self.token.cancel("superseded")
        else:
            self._submit(state, p)

    def _submit(self, state, p) -> None:
        self.busy = True
        self.token = token = rvmodel.CancelToken()
        self.started = time.monotonic()
        future = self.executor.submit(_owned_run, state.run, p, token, self.budget_s)
        future.add_done_callback(partial(self._done, partial(self._apply, state, p, future)))

    def _done(self, callback, future: Future) -> None:
        if self.closed:
            return
        try:
            self.doc.add_next_tick_callback(callback)
        except Exception:  # the session has gone; nothing to show the result in
            log.debug("session closed before the model finished", exc_info=True)

    def _apply(self, state, p, future: Future) -> None:
        from panel.io.state import set_curdoc

        with set_curdoc(self.doc), _held(self.doc):
            self._apply_held(state, p, future)

    def _apply_held(self, state, p, future: Future) -> None:
        self.busy = False
        self.token = None
        if self.suspended:
            self.pending = None
        elif self.pending is None:
            try:  # the last value wins: if the controls moved on without a request, run them
                now = state.parameters()
            except ValueError:
                now = p
            if now != p:
                self.pending = now
        if self.pending is not None:
            nxt, self.pending = self.pending, None
            self._submit(state, nxt)
        try:
            res, note = future.result()
        except rvmodel.RunTimeout as exc:
            state.fail(exc)
        except rvmodel.RunCancelled:
            pass  # superseded: the newer request is running
        except (ValueError, RuntimeError, ArithmeticError) as exc:
            state.fail(exc)
        except Exception as exc:  # keep the server serving whatever the model does
            log.exception("model failed")
            state.fail(RuntimeError(f"{type(exc).__name__}: {exc}"))
        else:
            state.apply(res, note)
        finally:
            state.computing = self.busy

    # --- uploads ------------------------------------------------------------------------
    def upload(self, state, data: bytes, filename: str) -> None:
        """Parse an uploaded trace on a worker thread; show it (or the message) on the loop."""
        self.upload_seq += 1
        seq = self.upload_seq
        future = self.executor.submit(measured.load_trace, data)
        future.add_done_callback(partial(self._done, partial(self._apply_upload, state, filename, seq, future)))

    def _apply_upload(self, state, filename, seq, future: Future) -> None:
        from panel.io.state import set_curdoc

        if seq != self.upload_seq:
            return  # a newer upload supersedes this one
        with set_curdoc(self.doc):
            try:
                df = future.result()
            except measured.MeasuredDataError as exc:
                state.upload_failed(filename, exc)
            except Exception as exc:
                log.exception("upload failed")
                state.upload_failed(filename, f"{type(exc).__name__}: {exc}")
            else:
                state.show_trace(df, filename)

    def close(self, *args) -> None:
        """The session ended: cancel its run, drop what is pending, apply nothing more."""
        self.closed = True
        self.suspend("session closed")

    def suspend(self, reason: str = "browser gone") -> None:
        """The browser has gone: cancel the run in flight and drop what is pending.

        (Not :meth:`close`: should the same page reconnect, its next change runs as usual.)
        """
        self.suspended = True
        self.pending = None
        if self.token is not None:
            self.token.cancel(reason)


#: A session's browser gone for this long (s) has its work cancelled; checked every
#: CONNECTION_CHECK_MS. (A closed page unsubscribes at once; a lost network when the
#: websocket times out. Bokeh does not reconnect a page to its session: nothing is lost.)
DISCONNECT_GRACE_S = 0.5
CONNECTION_CHECK_MS = 500
#: {document: callbacks for its browser going away}; weak: it keeps no session alive
_ON_LOST: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def watch_connection(doc, on_lost) -> bool:
    """Call ``on_lost()`` each time a served session's browser has been gone DISCONNECT_GRACE_S.

    One periodic callback per document reads its Bokeh server session's connection count
    (every callback given for the document is called). A session is watched once it has
    been connected (a session whose page never opened its websocket has no work to stop).
    Returns False (nothing watched) for a document that is not served (tests, stand-ins).
    """
    context = getattr(doc, "session_context", None)
    if context is None or not hasattr(doc, "add_periodic_callback"):
        return False
    if doc in _ON_LOST:
        _ON_LOST[doc].append(on_lost)
        return True
    callbacks = _ON_LOST[doc] = [on_lost]
    seen = {"connected": False, "lost": False}

    def check():
        session = getattr(context, "session", None)
        if session is None or getattr(session, "destroyed", False):
            return
        if session.connection_count > 0:
            seen.update(connected=True, lost=False)
        elif (
            seen["connected"]
            and not seen["lost"]
            and session.milliseconds_since_last_unsubscribe > 1e3 * DISCONNECT_GRACE_S
        ):
            seen["lost"] = True
            log.info("session %s: browser gone, its work is cancelled", getattr(context, "id", "?"))
            for fn in list(callbacks):
                try:
                    fn()
                except Exception:  # the others still run
                    log.exception("cancelling the work of a session whose browser has gone")

    doc.add_periodic_callback(check, CONNECTION_CHECK_MS)
    return True


#: A run still going after this (s) yields the CPU to the quick ones: its worker thread's
#: nice value is raised (Linux threads have their own) until the run ends.
DEPRIORITISE_AFTER_S = 1.0


def _held(doc):
    """Hold a session's document while a result is applied: its changes go in one message."""
    if hasattr(doc, "hold"):
        from panel.io import hold

        return hold(doc)
    return contextlib.nullcontext()  # a stand-in document (tests)


def _nice(tid: int, value: int) -> None:
    try:
        os.setpriority(os.PRIO_PROCESS, tid, value)
    except (OSError, AttributeError):  # lowering it again needs privileges; not on every OS
        pass


def _owned_run(run, p, token, budget_s):
    """``run(p)`` with its cancel token and budget; a long run gets a lower CPU priority.

    On two cores, two sessions' over-budget runs would otherwise take the CPU from every
    other session's quick runs for the whole budget.
    """
    tid = threading.get_native_id()
    base = os.getpriority(os.PRIO_PROCESS, tid) if hasattr(os, "getpriority") else 0
    timer = threading.Timer(DEPRIORITISE_AFTER_S, _nice, args=(tid, min(base + 10, 19)))
    timer.daemon = True
    timer.start()
    try:
        return run(p, cancel=token, timeout_s=budget_s)
    finally:
        timer.cancel()
        _nice(tid, base)


def warm_up() -> None:
    """Compile rvmodel's kernels and cache the default operating point (server start-up)."""
    try:
        cached_simulate(rvmodel.Parameters())
    except Exception:  # the first session will report the same error in its page
        log.exception("warm-up run of rvmodel failed")
