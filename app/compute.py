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
    """Run a state's model update on a worker thread and apply it on the session's loop.

    Installed as ``state.runner`` by the app when it is served. ``doc`` is the session's
    Bokeh document; ``add_next_tick_callback`` is the thread-safe way back onto its loop.
    """

    def __init__(self, doc):
        self.doc = doc
        self.generation = 0

    def __call__(self, state) -> None:
        try:
            p = state.parameters()
        except ValueError as exc:
            state.fail(exc)
            return
        self.generation += 1
        generation = self.generation
        state.computing = True
        future = _EXECUTOR.submit(state.run, p)
        future.add_done_callback(partial(self._done, state, generation))

    def _done(self, state, generation: int, future: Future) -> None:
        try:
            self.doc.add_next_tick_callback(partial(self._apply, state, generation, future))
        except Exception:  # the session has gone; nothing to show the result in
            log.debug("session closed before the model finished", exc_info=True)

    def _apply(self, state, generation: int, future: Future) -> None:
        if generation != self.generation:
            return  # a newer request is running; show that one
        from panel.io.state import set_curdoc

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
                state.computing = False


def warm_up() -> None:
    """Compile rvmodel's kernels and cache the default operating point (server start-up)."""
    try:
        cached_simulate(rvmodel.Parameters())
    except Exception:  # the first session will report the same error in its page
        log.exception("warm-up run of rvmodel failed")
