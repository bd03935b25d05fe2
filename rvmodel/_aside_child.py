"""The child processes' work for :mod:`rvmodel._aside`: compile the right-hand side, or the BDF
integrator, into the cache.

Apart from ``_aside`` because it drives the solver (``_aside`` sits below it); only the
children started by :func:`rvmodel._aside.start` import this module.
"""

from __future__ import annotations

import os
import time

import numba
import numpy as np

from . import _aside
from .numerics.kernel import FREE, rhs
from .physics import fluid


def _ideal_tables():
    """(grid, props, transport, entropy) of the ideal gas with a placeholder for the transport
    properties: the same array types as the real tables, without CoolProp."""
    return fluid._build_ideal(np.ones((3, fluid.N_T)))


def _setup():
    """The second child's set-up: a default one on :func:`_ideal_tables`. The solver is
    imported here: the first child does not need it."""
    from . import solver
    from .parameters import Parameters

    grid, props, transport, entropy = _ideal_tables()
    tab = fluid.FluidTables(grid, props, transport, "ideal", entropy)
    fluid.tables = lambda kind="real": tab
    s = solver.Setup(Parameters())
    return s, tab, solver._initial_state(s)


def compile_rhs() -> None:
    """The first child's work: compile the right-hand side for the argument types of a run
    (without running it, so without a set-up: :func:`_ideal_tables` give the table arrays'
    types); then (compiled or not) the file named by ``_aside.RHS_DONE_ENV``, for which the
    second child waits."""
    try:
        grid, props, transport, _ = _ideal_tables()
        vector = np.empty(1)
        rhs.compile((numba.float64, numba.typeof(vector), numba.typeof(vector), numba.typeof(grid),
                     numba.typeof(props), numba.typeof(transport), numba.typeof(vector), numba.typeof(vector),
                     numba.typeof(vector), numba.typeof(vector), numba.typeof(FREE.copy())))  # fmt: skip
    finally:
        done = os.environ.get(_aside.RHS_DONE_ENV)
        if done:
            with open(done, "w"):
                pass


def _load_rhs_after_first_child() -> None:
    """Where this process's typing of the BDF integrator reaches the right-hand side: wait
    for the first child's "done" file (while that child lives, at most _aside.WAIT_S), so
    that numba finds the right-hand side in the disk cache (its lookup comes before any
    compile) and loads it; if the first child ended without it, this process compiles it."""
    done = os.environ.get(_aside.RHS_DONE_ENV)
    pid = int(os.environ.get(_aside.RHS_PID_ENV) or 0)
    cache = getattr(rhs, "_cache", None)
    if not done or not pid or cache is None:
        return
    load = cache.load_overload

    def load_when_done(sig, target_context):
        deadline = time.monotonic() + _aside.WAIT_S
        while not os.path.exists(done) and _aside.alive(pid) and time.monotonic() < deadline:
            time.sleep(0.02)
        return load(sig, target_context)

    cache.load_overload = load_when_done


def compile_bdf() -> None:
    """The second child's work: one BDF call stopped before its first step, with the argument
    types of a default run (the right-hand side from the first child: see above)."""
    from . import solver

    s, _, y0 = _setup()
    _load_rhs_after_first_child()
    try:
        solver.run_revolution(s, y0, method="bdf", stop=np.ones(1, dtype=np.int64))
    except solver.RunStopped:
        pass
