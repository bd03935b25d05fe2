"""The second process's work for :mod:`rvmodel._aside`: compile the BDF integrator into the cache.

Apart from ``_aside`` because it drives the solver (``_aside`` sits below it); only the
child process started by :func:`rvmodel._aside.start` imports this module.
"""

from __future__ import annotations

import numpy as np

from . import solver
from .numerics.kernel import FREE, rhs
from .numerics.layout import N_AUX
from .parameters import Parameters
from .physics import fluid


def compile_bdf() -> None:
    """The child's work: one call of the right-hand side, then one BDF call stopped before its
    first step, with the argument types of a default run. The property tables are the ideal
    gas's with a placeholder for the transport properties: the same array types as the real
    tables, without CoolProp."""
    grid, props, transport, entropy = fluid._build_ideal(np.ones((3, fluid.N_T)))
    tab = fluid.FluidTables(grid, props, transport, "ideal", entropy)
    fluid.tables = lambda kind="real": tab
    s = solver.Setup(Parameters())
    y0 = solver._initial_state(s)
    # the right-hand side first, on its own (the integrator's typing would reach it only
    # part-way): the other process waits for it (wait_rhs)
    rhs(0.0, y0, s.P.copy(), tab.grid, tab.props, tab.transport, np.empty(y0.size), np.empty(N_AUX), np.empty(fluid.NQ),
        np.empty(fluid.NQ), FREE.copy())  # fmt: skip
    try:
        solver.run_revolution(s, y0, method="bdf", stop=np.ones(1, dtype=np.int64))
    except solver.RunStopped:
        pass
