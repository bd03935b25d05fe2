"""Compiling the right-hand side and the BDF integrator beside a cold start, in two more processes.

A cold default run needs the BDF integrator (``bdf.integrate_bdf``) of the accurate
revolutions, built for the expander (``numerics.expander``) over its right-hand side
(``kernel.rhs``); a run with a warm-up revolution also needs the Rosenbrock integrator
(``rosenbrock.integrate``). numba compiles in one interpreter one function after the other,
and the BDF integrator cannot be lowered before the right-hand side it calls is compiled.
When the BDF integrator is not in the disk cache, :func:`start` therefore starts two child
processes:

- the first compiles the right-hand side alone into the cache (for the argument types of a
  run, without running it);
- the second compiles the BDF integrator (one call with the argument types of a real run
  that stops at once). Its first passes (the bytecode, the inlining of the loop's pieces,
  about a quarter of its compile) do not need the right-hand side; where its typing reaches
  the call of it, it waits for the first child and loads the right-hand side from the cache
  instead of compiling a second copy (``_aside_child``).

Meanwhile this process builds the property tables and, for a warm-up, compiles the
Rosenbrock integrator once the right-hand side is in the cache (:func:`wait_rhs`);
:func:`wait`, before the first BDF revolution, waits for the second child, and this process
then loads the BDF integrator from the cache. On two cores the wall time of a cold start
falls by about the right-hand side's compile (docs/first-start.md).

Nothing changes where there is no disk cache, with ``NUMBA_DISABLE_JIT=1``, with a filled
cache, or if a child fails: this process (or the second child) then compiles what it needs
itself.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time

from . import _jit
from .numerics.bdf import integrate_bdf
from .numerics.kernel import rhs

#: Longest wait for a child (s); after it the child is stopped and this process compiles.
WAIT_S = 600.0

#: The environment variables that tell the second child which file the first one writes
#: when it is done (whether it compiled or failed) and the first one's process id: the second
#: waits for the file while that process lives (_aside_child).
RHS_DONE_ENV = "RVMODEL_ASIDE_RHS_DONE"
RHS_PID_ENV = "RVMODEL_ASIDE_RHS_PID"

_lock = threading.Lock()
_child: subprocess.Popen | None = None  # the second child: the BDF integrator
_rhs_child: subprocess.Popen | None = None  # the first: the right-hand side
_done_dir: str | None = None  # the folder of the first child's "done" file
_started = False

_CHILD = """
import sys
if {here!r} not in sys.path:
    sys.path.insert(0, {here!r})
from rvmodel import _aside_child
_aside_child.{work}()
"""


def _in_cache(f) -> bool:
    """True if the compiled function ``f`` is compiled here or has an index in the disk cache
    (or is not jitted: nothing to compile)."""
    if not hasattr(f, "overloads") or f.overloads:
        return True
    try:
        return os.path.exists(f._cache._cache_file._index_path)
    except AttributeError:
        return True


def _cached() -> bool:
    """True if the BDF integrator needs no child (see :func:`_in_cache`; or there is no disk
    cache for a child to fill)."""
    return _jit.CACHE_DIR is None or _in_cache(integrate_bdf)


def _spawn(work: str, env: dict) -> subprocess.Popen | None:
    # this rvmodel, however this process found it (another would fill another cache folder)
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        return subprocess.Popen([sys.executable, "-c", _CHILD.format(here=here, work=work)], env=env,
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)  # fmt: skip
    except OSError:
        return None


def start() -> None:
    """Start the children that compile the right-hand side and the BDF integrator into the
    cache (once a process, and only if the integrator is not cached)."""
    global _child, _rhs_child, _done_dir, _started
    with _lock:
        if _started:
            return
        _started = True
        if _cached():
            return
        env = dict(os.environ, RVMODEL_CACHE=os.path.dirname(_jit.CACHE_DIR))
        if not _in_cache(rhs):
            _done_dir = tempfile.mkdtemp(prefix="rvmodel-aside-")
            done = os.path.join(_done_dir, "rhs-done")
            _rhs_child = _spawn("compile_rhs", dict(env, **{RHS_DONE_ENV: done}))
            if _rhs_child is not None:
                env.update({RHS_DONE_ENV: done, RHS_PID_ENV: str(_rhs_child.pid)})
        _child = _spawn("compile_bdf", env)


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs (False once it has ended, also while it is a zombie)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rpartition(")")[2].split()[0] != "Z"
    except (OSError, IndexError):
        return True  # no /proc: it exists


def _wait_for(child: subprocess.Popen, stop) -> bool:
    """Wait for ``child`` to end (at most WAIT_S, then it is stopped); False if ``stop`` was set meanwhile."""
    deadline = time.monotonic() + WAIT_S
    while child.poll() is None:
        if stop is not None and stop[0] != 0:
            return False
        if time.monotonic() > deadline:
            child.kill()
            child.wait()
            break
        time.sleep(0.02)
    return True


def wait(stop=None) -> bool:
    """Wait for the children (if they run); False if ``stop`` was set meanwhile."""
    global _child, _rhs_child, _done_dir
    with _lock:
        if _child is not None:
            if not _wait_for(_child, stop):
                return False
            _child = None
        if _rhs_child is not None:
            if not _wait_for(_rhs_child, stop):
                return False
            _rhs_child = None
        if _done_dir is not None:
            shutil.rmtree(_done_dir, ignore_errors=True)
            _done_dir = None
    return True


def wait_rhs(stop=None) -> None:
    """Before the Rosenbrock integrator compiles here: wait (at most WAIT_S) for the child that
    compiles the right-hand side, so that this process loads it from the cache rather than
    compiling a second copy."""
    global _rhs_child
    with _lock:
        child = _rhs_child
        if child is None or rhs.overloads:
            return
        if _wait_for(child, stop):
            _rhs_child = None
