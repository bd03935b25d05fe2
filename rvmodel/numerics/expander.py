"""The expander as a problem of the step loops (problem.make_problem).

Its right-hand side is ``kernel.rhs`` with the parameter vector and the property tables
(``args`` = (P, grid, props, transport, knocks): :func:`args`; inside the loops the record
:class:`Args` of the same fields, :func:`pack_args`); its own parts reach the loops
through the hooks: a stage is physical while masses, temperatures and the speed are
positive; each step holds the flows' directions of its start (rosenbrock, "Flow
reversals"); the output rows, step ends and samples inside a step record the load
torque's extremes, and with a slot clearance (``knocks``) the largest contact force and the
vane knocks (a contact that starts faster than contact.KNOCK_SPEED_MIN), where a step in
contact is sampled inside.

``rosenbrock.integrate`` (the warm-up's) and ``bdf.integrate_bdf`` (the default) are the
loops built for it, each at the end of its module; the solver calls them
(solver.run_revolution).
"""

from __future__ import annotations

import numpy as np

from .._jit import inline_jit
from ..physics import fluid
from ..physics.contact import KNOCK_SPEED_MIN
from . import kernel
from .layout import AUX, COUNT, EXTREME, FLOW, LOCK, N_AUX, N_DYN_RIGID, N_POSITIVE, PARAM
from .problem import make_problem, record


def args(P, tab, nd):
    """The expander's ``args`` for the loops: the parameter vector P (layout.PARAM), the
    fluid tables' arrays and whether the vane may knock (nd states beyond the rigid vane's)."""
    return (P, tab.grid, tab.props, tab.transport, bool(nd > N_DYN_RIGID))


#: The expander's arguments as the hooks get them (problem.record: one reference to hand on,
#: where the tuple's four arrays would each be counted at every hook).
Args, ArgsType = record("Args", "P grid props transport knocks", __name__)


@inline_jit
def pack_args(args):
    """The record :class:`Args` from the tuple of :func:`args`."""
    return Args(args[0], args[1], args[2], args[3], args[4])


@inline_jit
def rhs_args(args):
    """What kernel.rhs takes between the state and dy/dθ: (P, grid, props, transport)."""
    return (args.P, args.grid, args.props, args.transport)


@inline_jit
def physical(y):
    """Masses, temperatures and the speed strictly positive (and not NaN)."""
    for i in range(N_POSITIVE):
        if not (y[i] > 0.0):
            return False
    return True


@inline_jit
def hold(y_aux, args, lock):
    """Hold each port flow and the leakage in the direction its pressure difference has at the
    step's start (outputs ``y_aux`` there): the stages of the step then see one smooth
    right-hand side (kernel.rhs, ``lock``)."""
    P = args.P
    p_s, p_d = y_aux[AUX.PS], y_aux[AUX.PD]
    lock[LOCK.INLET] = FLOW.FORWARD if P[PARAM.PIN] >= p_s else FLOW.BACKWARD
    lock[LOCK.OUTLET] = FLOW.FORWARD if p_d >= P[PARAM.POUT] else FLOW.BACKWARD
    lock[LOCK.LEAK] = FLOW.FORWARD if p_s >= p_d else FLOW.BACKWARD


@inline_jit
def scratch():
    """kernel.rhs's work arrays: the two chambers' property sets (fluid.NQ,)."""
    return (np.empty(fluid.NQ), np.empty(fluid.NQ))


@inline_jit
def free_lock():
    """A writable copy of kernel.FREE (every flow carries its upstream's enthalpy)."""
    return np.zeros(LOCK.N, dtype=np.int64)  # FLOW.FREE == 0


@inline_jit
def new_aux():
    return np.empty(N_AUX)


@inline_jit
def observe_start(theta, y, aux, args, extremes, contact):
    """The extremes from the first row; the contact state there (with knocks)."""
    extremes[EXTREME.F_MAX] = 0.0
    extremes[EXTREME.T_MAX] = aux[AUX.LOAD]
    extremes[EXTREME.T_MIN] = aux[AUX.LOAD]
    if args.knocks:
        contact[0], contact[1] = kernel.contact_state(theta, y, args.P)


@inline_jit
def observe_row(aux, extremes):
    """The load torque's extremes (N·m) at an output row."""
    extremes[EXTREME.T_MAX] = max(extremes[EXTREME.T_MAX], aux[AUX.LOAD])
    extremes[EXTREME.T_MIN] = min(extremes[EXTREME.T_MIN], aux[AUX.LOAD])


@inline_jit
def observe_inside(aux, extremes):
    """Largest |contact force| (N) and the torque extremes at a sample inside a step."""
    extremes[EXTREME.F_MAX] = max(extremes[EXTREME.F_MAX], abs(aux[AUX.FC]))
    extremes[EXTREME.T_MAX] = max(extremes[EXTREME.T_MAX], aux[AUX.LOAD])
    extremes[EXTREME.T_MIN] = min(extremes[EXTREME.T_MIN], aux[AUX.LOAD])


@inline_jit
def observe_end(theta, y, aux, args, extremes, counts, events, contact):
    """Torque extremes and contact force at a step end; a knock where a contact starts fast
    (events: angle, rad, and approach speed, m/s); ``contact`` (δ, dδ/dt) kept for the next."""
    extremes[EXTREME.T_MAX] = max(extremes[EXTREME.T_MAX], aux[AUX.LOAD])
    extremes[EXTREME.T_MIN] = min(extremes[EXTREME.T_MIN], aux[AUX.LOAD])
    if args.knocks:
        extremes[EXTREME.F_MAX] = max(extremes[EXTREME.F_MAX], abs(aux[AUX.FC]))
        delta, v = kernel.contact_state(theta, y, args.P)
        if contact[0] <= 0.0 < delta and max(v, contact[1]) > KNOCK_SPEED_MIN:
            n_ev = counts[COUNT.EVENTS]
            if n_ev < events.shape[0]:
                events[n_ev, 0] = theta
                events[n_ev, 1] = max(v, contact[1])
            counts[COUNT.EVENTS] = n_ev + 1
        contact[0] = delta
        contact[1] = v


@inline_jit
def in_contact(aux, args, contact):
    """In contact at either end of the step just taken (with knocks)."""
    return args.knocks and (contact[0] > 0.0 or aux[AUX.FC] != 0.0)


@inline_jit
def contact_depth(theta, y, args):
    """The vane's penetration δ (m) into its slot wall at (θ, y)."""
    delta, _ = kernel.contact_state(theta, y, args.P)
    return delta


EXPANDER = make_problem("expander", pack_args=pack_args, rhs_args=rhs_args, rhs=kernel.rhs, physical=physical,
                        hold=hold, scratch=scratch, free_lock=free_lock, new_aux=new_aux, observe_start=observe_start,
                        observe_row=observe_row, observe_inside=observe_inside, observe_end=observe_end,
                        in_contact=in_contact,
                        contact_depth=contact_depth)  # fmt: skip

