"""Running rvmodel for the dashboard: a bounded result cache and an off-loop runner.

The cache is per server process and shared by the sessions (results are immutable); it keys
on the whole :class:`rvmodel.Parameters` record. The runner keeps the Tornado event loop
free while the model runs, so the computing indicator shows and other sessions keep being
served; only the newest request of a session is applied.
"""

from __future__ import annotations

import logging
from concurrent.futures import Future, ThreadPoolExecutor
from functools import partial

import panel as pn

import rvmodel

log = logging.getLogger(__name__)

#: Results kept per process (a result is ~60 kB: 361 rows x 16 columns).
CACHE_ITEMS = 128

# Module level on purpose: shared by all sessions of the process, holds no session object.
_EXECUTOR = ThreadPoolExecutor(max_workers=2, thread_name_prefix="rvmodel")


def _simulate(p: rvmodel.Parameters):
    return rvmodel.simulate(p)


#: rvmodel.simulate with a bounded per-process cache (exceptions are not cached).
cached_simulate = pn.cache(_simulate, max_items=CACHE_ITEMS, policy="LRU")


class SessionRunner:
    """Run a state's model updates on a worker thread and apply them on the session's loop.

    Installed as ``state.runner`` by the app when it is served. ``doc`` is the session's
    Bokeh document; ``add_next_tick_callback`` is the thread-safe way back onto its loop.
    One run per session is in flight at a time: requests made meanwhile (a slider being
    dragged) collapse into the newest one, which runs next, so results arrive in order and
    the plots follow the drag without a queue of stale runs.
    """

    def __init__(self, doc):
        self.doc = doc
        self.busy = False
        self.pending: rvmodel.Parameters | None = None

    def __call__(self, state) -> None:
        try:
            p = state.parameters()
        except ValueError as exc:
            state.fail(exc)
            return
        state.computing = True
        if self.busy:
            self.pending = p
        else:
            self._submit(state, p)

    def _submit(self, state, p) -> None:
        self.busy = True
        future = _EXECUTOR.submit(state.run, p)
        future.add_done_callback(partial(self._done, state))

    def _done(self, state, future: Future) -> None:
        try:
            self.doc.add_next_tick_callback(partial(self._apply, state, future))
        except Exception:  # the session has gone; nothing to show the result in
            log.debug("session closed before the model finished", exc_info=True)

    def _apply(self, state, future: Future) -> None:
        from panel.io.state import set_curdoc

        self.busy = False
        if self.pending is not None:
            p, self.pending = self.pending, None
            self._submit(state, p)
        with set_curdoc(self.doc):
            try:
                res, note = future.result()
            except (ValueError, RuntimeError, ArithmeticError) as exc:
                state.fail(exc)
            except Exception as exc:  # keep the server serving whatever the model does
                log.exception("model failed")
                state.fail(RuntimeError(f"{type(exc).__name__}: {exc}"))
            else:
                state.apply(res, note)
            finally:
                state.computing = self.busy


def warm_up() -> None:
    """Compile rvmodel's kernels and cache the default operating point (server start-up)."""
    try:
        cached_simulate(rvmodel.Parameters())
    except Exception:  # the first session will report the same error in its page
        log.exception("warm-up run of rvmodel failed")
