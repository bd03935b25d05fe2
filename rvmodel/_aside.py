"""Compiling the BDF integrator beside a cold start, in a second process.

A cold default run needs both integrators: the Rosenbrock one (``rosenbrock.integrate``)
for the warm-up revolution and the BDF one (``bdf.integrate_bdf``) for the accurate
revolutions, both built for the expander (``numerics.expander``). Compiled in one
interpreter they come one after the other (numba compiles under one lock). When the BDF
integrator is not in the disk cache, :func:`start` has a child process compile it into the
cache, by one call with the argument types of a real run that stops at once, while this
process builds the property tables, compiles the Rosenbrock integrator (on the right-hand
side the child compiled first and put in the cache: :func:`wait_rhs`) and runs the
warm-up; :func:`wait`, before the first BDF revolution, waits for the child, and this process
then loads the BDF integrator from the cache. The wall time of a cold start on two cores
falls by about the smaller integrator's compile (docs/first-start.md).

Nothing changes where there is no disk cache, with ``NUMBA_DISABLE_JIT=1``, with a filled
cache, or if the child fails: this process then compiles what it needs itself.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

from . import _jit
from .numerics.bdf import integrate_bdf
from .numerics.kernel import rhs

#: Longest wait for the child (s); after it the child is stopped and this process compiles.
WAIT_S = 600.0

_lock = threading.Lock()
_child: subprocess.Popen | None = None
_started = False

_CHILD = """
import sys
if {here!r} not in sys.path:
    sys.path.insert(0, {here!r})
from rvmodel._aside_child import compile_bdf
compile_bdf()
"""

def _cached() -> bool:
    """True if the BDF integrator is compiled here or has an index in the disk cache (or
    cannot be compiled elsewhere: no disk cache, or not jitted)."""
    if _jit.CACHE_DIR is None or not hasattr(integrate_bdf, "overloads") or integrate_bdf.overloads:
        return True
    try:
        return os.path.exists(integrate_bdf._cache._cache_file._index_path)
    except AttributeError:
        return True

def start() -> None:
    """Start the child that compiles the BDF integrator into the cache (once a process, and
    only if it is not cached)."""
    global _child, _started
    with _lock:
        if _started:
            return
        _started = True
        if _cached():
            return
        env = dict(os.environ, RVMODEL_CACHE=os.path.dirname(_jit.CACHE_DIR))
        # this rvmodel, however this process found it (another would fill another cache folder)
        here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        code = _CHILD.format(here=here)
        try:
            _child = subprocess.Popen([sys.executable, "-c", code], env=env, stdin=subprocess.DEVNULL,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
        except OSError:
            _child = None

def wait(stop=None) -> bool:
    """Wait for the child (if one runs); False if ``stop`` was set meanwhile."""
    global _child
    with _lock:
        child = _child
        if child is None:
            return True
        deadline = time.monotonic() + WAIT_S
        while child.poll() is None:
            if stop is not None and stop[0] != 0:
                return False
            if time.monotonic() > deadline:
                child.kill()
                child.wait()
                break
            time.sleep(0.02)
        _child = None
    return True

def wait_rhs(stop=None) -> None:
    """Before the Rosenbrock integrator compiles here: wait (while the child runs, at most
    WAIT_S) until the child has put the right-hand side, which it compiles first, in the
    cache, so that this process loads it rather than compiling a second copy."""
    with _lock:
        child = _child
    if child is None or rhs.overloads:
        return
    try:
        index = rhs._cache._cache_file._index_path
    except AttributeError:
        return
    deadline = time.monotonic() + WAIT_S
    while not os.path.exists(index) and child.poll() is None and time.monotonic() < deadline:
        if stop is not None and stop[0] != 0:
            return
        time.sleep(0.02)
