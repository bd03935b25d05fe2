"""The public record of one integrated revolution, from which :class:`rvmodel.Result` is built.

``rvmodel.simulate(p).run`` is the last revolution of the periodic steady state: the state
it started from, the parameter vector it was integrated with (including the motor's
zero-torque speed the controller chose), the 1° rows of the state and auxiliary vectors,
the knocks, the step counts and a trace of every attempted step. Tests, the benchmark and
the LSODA reference (tests/_reference.py) integrate the same revolution from it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .numerics.layout import AUX_TABLE, PARAM_TABLE, STATE_TABLE, unpack


@dataclass(frozen=True)
class Run:
    """One revolution, θ = 0 … 2π.

    Attributes
    ----------
    setup : rvmodel.solver.Setup (SI quantities derived from the parameters, fluid tables)
    y0 : (N_STATE,) state at θ = 0 (layout.STATE)
    P : (N_PARAM,) parameter vector of this revolution (layout.PARAM)
    theta : (361,) output angles, rad
    y, aux : (361, N_STATE), (361, N_AUX) state and auxiliary outputs at ``theta``
        (layout.STATE, layout.AUX; the rows between step ends come from the method's dense output)
    events : (n, 2) angle (rad) and approach speed (m/s) of each stored knock
    n_events : knocks counted (may exceed the stored rows)
    counts : dict: steps, rejected, jacobians, rhs (right-hand-side evaluations), events
    f_max : largest |contact force| at any step end or output row, N
    t_max, t_min : largest and smallest output torque at any step end or output row, N·m
    h_last : the step size the integrator would take next, rad
    method, rtol : integration method and relative tolerance
    trace : (n_tries, 4) start angle (rad), step (rad), error norm and worst state index of
        every attempted step (rejected ones have an error norm above 1)
    """

    setup: object
    y0: np.ndarray
    P: np.ndarray
    theta: np.ndarray
    y: np.ndarray
    aux: np.ndarray
    events: np.ndarray
    n_events: int
    counts: dict
    f_max: float
    t_max: float
    t_min: float
    h_last: float
    method: str
    rtol: float
    trace: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))

    def state(self) -> dict:
        """The state rows by name (layout.STATE_TABLE): ``run.state()["TS"]`` in K."""
        return unpack(STATE_TABLE, self.y)

    def outputs(self) -> dict:
        """The auxiliary rows by name (layout.AUX_TABLE): ``run.outputs()["PS"]`` in Pa."""
        return unpack(AUX_TABLE, self.aux)

    def params(self) -> dict:
        """The parameter vector by name (layout.PARAM_TABLE), SI units."""
        return unpack(PARAM_TABLE, self.P)
