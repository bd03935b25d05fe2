"""The public record of one integrated revolution, from which :class:`rvmodel.Result` is built.

``rvmodel.simulate(p).run`` is the last revolution of the periodic steady state: the state
it started from, the parameter vector it was integrated with (including the motor's
zero-torque speed the controller chose), the 1° rows of the state and auxiliary vectors,
the knocks, the step counts and a trace of every attempted step. Tests, the benchmark and
the LSODA reference (tests/_reference.py) integrate the same revolution from it.
"""

from __future__ import annotations

from dataclasses import InitVar, dataclass, field

import numpy as np

from .numerics.layout import AUX_TABLE, PARAM, PARAM_TABLE, STATE_TABLE, SWITCH, unpack


@dataclass(frozen=True)
class Run:
    """One revolution, θ = 0 … 2π.

    Attributes
    ----------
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
    parameters : rvmodel.Parameters the revolution was integrated for (its ``rtol`` the one
        used; ``rvmodel.solver.Setup(run.parameters)`` rebuilds the solver's set-up, e.g. to
        integrate the revolution again with ``rvmodel.solver.run_revolution``)
    tables : the fluid property tables its right-hand side read (rvmodel.physics.fluid.FluidTables)
    rotor_inertia_kgm2, cylinder_inertia_kgm2 : the rotor's and the cylinder's inertia on the
        expander side of the torque transducer (a flywheel included), for the torque components

    ``Run(setup=s, ...)`` (how :func:`rvmodel.solver.run_revolution` builds it) takes the last
    four from the solver's set-up ``s`` and keeps only them, not the set-up.
    """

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
    parameters: object = None
    tables: object = field(default=None, repr=False)
    rotor_inertia_kgm2: float = float("nan")
    cylinder_inertia_kgm2: float = float("nan")
    setup: InitVar[object] = None

    def __post_init__(self, setup):
        if setup is not None:
            for name, value in (
                ("parameters", setup.params),
                ("tables", setup.tab),
                ("rotor_inertia_kgm2", setup.i_rotor),
                ("cylinder_inertia_kgm2", setup.i_cyl),
            ):
                object.__setattr__(self, name, value)  # (frozen: set once, here)

    @property
    def clearance(self) -> bool:
        """The vane has a slot clearance (its own angle and the cylinder's speed are states)."""
        return self.parameters.slot_clearance_mm > 0.0

    @property
    def coupled(self) -> bool:
        """The motor rotor sits behind the transducer coupling's compliance (its own state)."""
        return bool(self.P[PARAM.COUPLED] == SWITCH.ON)

    def state(self) -> dict:
        """The state rows by name (layout.STATE_TABLE): ``run.state()["TS"]`` in K."""
        return unpack(STATE_TABLE, self.y)

    def outputs(self) -> dict:
        """The auxiliary rows by name (layout.AUX_TABLE): ``run.outputs()["PS"]`` in Pa."""
        return unpack(AUX_TABLE, self.aux)

    def params(self) -> dict:
        """The parameter vector by name (layout.PARAM_TABLE), SI units."""
        return unpack(PARAM_TABLE, self.P)
