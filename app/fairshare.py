"""Fair shares of the server's study pool: sessions take turns, a session's points can be stopped.

The pool itself is the standard library's :class:`concurrent.futures.ProcessPoolExecutor`
(:func:`rvmodel.studies.sweeps.process_pool`). On top of it, :class:`FairPool` admits tasks so
that the sessions of a class share it: the pool never holds more tasks than it has
workers (``slots``), and when a slot frees it goes to the session with the fewest tasks in
the pool, the one served longest ago among equals (round robin). So a study of 400 points
started first does not queue ahead of everyone else's: a second study's first point starts
as soon as one point of the first ends (≈ 0.1–1 s), and two studies then share the workers
half and half. A lone study gets every worker.

Each slot has a cancel flag in memory shared with the workers
(:func:`rvmodel.studies.sweeps.cancel_flag_array`); a task runs as
``sweeps.in_cancel_slot(slot, fn, ...)``, so its points' cancel tokens read that flag and
:meth:`SessionExecutor.shutdown` (the session's study is cancelled or its browser has gone)
stops a running point within one integrator step, not at the end of its time budget.

:meth:`FairPool.session` gives a session its own :class:`concurrent.futures.Executor`
view (what :func:`rvmodel.sweep` takes as ``executor=``); its futures are ordinary
:class:`concurrent.futures.Future` objects. The admission (a few dozen lines) is the only
scheduling written here: queueing, processes and results are the standard library's.
"""

from __future__ import annotations

import itertools
import logging
import threading
from collections import deque
from concurrent.futures import BrokenExecutor, Executor, Future

from rvmodel.studies import sweeps

log = logging.getLogger(__name__)


class FairPool:
    """A process pool shared fairly by sessions (module docstring).

    ``pool_factory(cancel_flags)`` makes the underlying executor (``sweeps.process_pool``);
    it is made on first use and again after it broke (a worker killed).
    """

    def __init__(self, slots: int, pool_factory):
        self.slots = max(1, int(slots))
        self._factory = pool_factory
        self._flags = sweeps.cancel_flag_array(self.slots)
        self._pool = None
        self._lock = threading.Lock()  # admission
        self._pool_lock = threading.Lock()  # making the pool
        self._free = list(range(self.slots))
        self._sessions: list[SessionExecutor] = []  # sessions with tasks waiting or running
        self._turn = itertools.count()

    def session(self, name: str = "") -> SessionExecutor:
        """A new executor for one session's tasks."""
        return SessionExecutor(self, name)

    # --- admission ----------------------------------------------------------------------
    # The admission lock is never held while the pool is called: the pool runs done
    # callbacks (``_finished``) under its own lock when it breaks.
    def _enqueue(self, session: SessionExecutor, item) -> None:
        with self._lock:
            session._waiting.append(item)
            if session not in self._sessions:
                self._sessions.append(session)
        self._pump()

    def _next(self):
        """The next task to start, its slot taken (under the lock); None if no slot or no task."""
        while self._free:
            waiting = [s for s in self._sessions if s._waiting]
            if not waiting:
                return None
            # the fewest tasks in the pool first, then the one served longest ago
            session = min(waiting, key=lambda s: (len(s._running), s._last_turn))
            future, fn, args = session._waiting.popleft()
            if not future.set_running_or_notify_cancel():
                continue  # cancelled while it waited
            slot = self._free.pop()
            session._last_turn = next(self._turn)
            session._running[future] = slot
            self._flags[slot] = 0
            return session, future, slot, fn, args
        return None

    def _pump(self) -> None:
        """Start tasks while slots are free."""
        while True:
            with self._lock:
                task = self._next()
            if task is None:
                return
            session, future, slot, fn, args = task
            try:
                pool, inner = self._submit(sweeps.in_cancel_slot, slot, fn, *args)
            except Exception as exc:  # noqa: BLE001 - no pool could be started: fail this task
                with self._lock:
                    self._release(session, future, slot)
                future.set_exception(exc)
                continue
            inner.add_done_callback(lambda f, t=(session, future, slot, pool): self._finished(*t, f))

    def _submit(self, *args):
        """(pool, future) of a submission; a broken pool (a worker was killed) is replaced once."""
        for attempt in (1, 2):
            with self._pool_lock:
                if self._pool is None:
                    self._pool = self._factory(self._flags)
                pool = self._pool
            try:
                return pool, pool.submit(*args)
            except BrokenExecutor as exc:
                log.warning("study pool: %s; starting a new one", exc)
                self._forget(pool)
                if attempt == 2:
                    raise
        raise AssertionError("unreachable")

    def _forget(self, pool) -> None:
        with self._pool_lock:
            if self._pool is pool:
                self._pool = None

    def _release(self, session, future, slot) -> None:
        session._running.pop(future, None)
        self._free.append(slot)
        if not session._waiting and not session._running and session in self._sessions:
            self._sessions.remove(session)

    def _finished(self, session, future: Future, slot: int, pool, inner: Future) -> None:
        exc = inner.exception() if not inner.cancelled() else RuntimeError("the study pool dropped the task")
        if isinstance(exc, BrokenExecutor):
            self._forget(pool)  # (called under that pool's lock: the next task goes to a new pool)
        with self._lock:
            self._release(session, future, slot)
        if exc is not None:
            future.set_exception(exc)
        else:
            future.set_result(inner.result())
        self._pump()

    def _stop_one(self, session: SessionExecutor, future: Future) -> None:
        with self._lock:
            slot = session._running.get(future)
            if slot is not None:
                self._flags[slot] = 1

    def _stop(self, session: SessionExecutor) -> None:
        """Drop a session's waiting tasks and raise the cancel flags of its running ones."""
        with self._lock:
            while session._waiting:
                session._waiting.popleft()[0].cancel()
            for slot in session._running.values():
                self._flags[slot] = 1
            if not session._running and session in self._sessions:
                self._sessions.remove(session)

    # --- for tests and the load script ------------------------------------------------------
    def running(self) -> dict[str, int]:
        """{session name: tasks in the pool now}."""
        with self._lock:
            return {s.name: len(s._running) for s in self._sessions if s._running}

    def shutdown(self) -> None:
        with self._pool_lock:
            pool, self._pool = self._pool, None
        with self._lock:
            sessions = list(self._sessions)
        for s in sessions:
            self._stop(s)
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)


class SessionExecutor(Executor):
    """One session's view of a :class:`FairPool` (an Executor for ``rvmodel.sweep``)."""

    def __init__(self, pool: FairPool, name: str = ""):
        self.fair = pool
        self.name = name
        self._max_workers = pool.slots  # read by rvmodel.sweep for its batch size
        self._waiting: deque = deque()
        self._running: dict[Future, int] = {}
        self._last_turn = -1
        self._closed = False

    def submit(self, fn, /, *args, **kwargs):
        if kwargs:
            raise TypeError("SessionExecutor.submit takes positional arguments only")
        if self._closed:
            raise RuntimeError("this session's executor is shut down")
        future = _Future(self)
        self.fair._enqueue(self, (future, fn, args))
        return future

    def stop(self) -> None:
        """Cancel what waits and stop what runs (the session may submit again afterwards)."""
        self.fair._stop(self)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._closed = True
        self.stop()


class _Future(Future):
    """A Future whose ``cancel()`` also stops its point if it is running.

    (``cancel()`` still returns False then, as for any running future: its result, a
    ``RunCancelled`` error row, arrives within one integrator step.) ``rvmodel.sweep``
    cancels every future it has not read when it stops, so a cancelled study stops its
    running points too.
    """

    def __init__(self, owner: SessionExecutor):
        super().__init__()
        self._owner = owner

    def cancel(self) -> bool:
        if super().cancel():
            return True
        if self.running():
            self._owner.fair._stop_one(self._owner, self)
        return False
