"""The right-hand side of the expander's equations in crank angle: d/dθ = (1/ω) d/dt.

The state vector holds the two chambers, the rotor speed, the time and running integrals
used for the mass and energy books. Parameters travel as one float array ``P`` so that the
compiled code takes plain arrays; the solver builds it from :class:`rvmodel.Parameters` in
SI units. The slots of all three vectors (y, P, aux) are declared in :mod:`rvmodel.numerics.layout`.
"""

from __future__ import annotations

import numpy as np

from .._jit import jit
from ..physics import fluid
from ..physics.chambers import temperature_rate
from ..physics.dynamics import clearance_dynamics_losses, rigid_dynamics, slot_displacement
from ..physics.flows import internal_leakage, nozzle_flow, ramp
from ..physics.geometry import (
    TWO_PI,
    _chamber_volumes,
    _chamber_wall_areas,
    _gamma,
    _kinematic_ratio,
    _kinematic_ratio_derivative,
    _vane_length_derivative,
    trig,
)
from ..physics.heat import heat_flow
from ..physics.loads import friction_torque, motor_torque
from ..physics.supply import plenum_rates
from .layout import AUX, FLOW, FRICTION, LEAK, LOAD, LOCK, N_MOTOR, PARAM, STATE, SWITCH, VARIANT

# Every slot of y (state), P (parameters) and aux (outputs) is declared in rvmodel.numerics.layout.

#: The lock that holds nothing: every flow carries its upstream's enthalpy (layout.FLOW.FREE).
FREE = np.zeros(LOCK.N, dtype=np.int64)


@jit
def forward(lock, path, free_forward):
    """Whether the flow ``path`` (layout.LOCK) counts as forward: as locked, or as its sign says."""
    code = lock[path]
    if code == FLOW.FREE:
        return free_forward
    return code == FLOW.FORWARD


@jit
def contact_state(theta, y, P):
    """Penetration δ = |s| − c (m) and approach speed dδ/dt (m/s) of the vane in its slot."""
    rr, rc = P[PARAM.RR], P[PARAM.RC]
    s_n, s_dot = slot_displacement(theta, y[STATE.PHI], y[STATE.WC], y[STATE.W], rr, rc)
    delta = abs(s_n) - P[PARAM.CLEAR]
    return delta, (s_dot if s_n >= 0.0 else -s_dot)


@jit
def rhs(theta, y, P, grid, props, transport, dy, aux, st_s, st_d, lock):
    """dy/dθ at rotor angle θ (rad, 0..2π of the current revolution) into ``dy``.

    ``aux`` receives pressures, volumes, torques and flows (layout.AUX); ``st_s`` and
    ``st_d`` are work arrays (fluid.NQ,) for the two chamber property sets.

    ``lock`` (int64, layout.LOCK) says, for each port and the leakage, which enthalpy its
    flow carries: the upstream one, as the pressure difference says (FLOW.FREE, the
    physics: pass :data:`FREE`), or that of the direction the integrator holds over one
    step (FLOW.FORWARD / BACKWARD); for the leakage the held direction also picks the side
    whose viscosity the channel law uses (so the leak flow changes too, but only in a stage
    past a reversal, where Δp and the flow are small). Where a flow changes sign the
    carried enthalpy switches:
    the right-hand side is continuous there (the flow is zero) but its slope jumps by
    dṁ/dp · Δh, which near an open port (large dṁ/dp) is a kink the step control trips
    over. The step control sees a smooth function if each step holds the directions of its
    start (integrator, "Flow reversals"). A held direction differs from the free one only
    where a stage, or the step's own end, is past a reversal; outputs and step ends are
    evaluated free.
    """
    rr, rc, length = P[PARAM.RR], P[PARAM.RC], P[PARAM.L]
    m_s, t_s, m_d, t_d, w = y[STATE.MS], y[STATE.TS], y[STATE.MD], y[STATE.TD], y[STATE.W]
    # Every element of y and P used below is read here, and st_s/st_d right after props_at, so
    # that each array's last use is on the main line, not in a branch: numba reference-counts
    # array arguments (atomic, ~5 ns each) and its pruning pass removes the count only where
    # the release is not spread over branches (_jit.inline_jit).
    phi, w_c, psi, w_m = y[STATE.PHI], y[STATE.WC], y[STATE.PSI], y[STATE.WM]
    t_wall, h_in, h_out, j_m = P[PARAM.TWALL], P[PARAM.HIN], P[PARAM.HOUT], P[PARAM.JM]
    i_r, i_c, w_0 = P[PARAM.IR], P[PARAM.IC], P[PARAM.W0]
    m_pl, t_pl, a_sup, v_pl = y[STATE.PM], y[STATE.PT], P[PARAM.ASUP], P[PARAM.VPL]
    p_res, t_res = P[PARAM.PIN], P[PARAM.TIN]

    # geometry and kinematics: sin θ, cos θ, √(R_c² − ε² sin²θ) and γ once for all of them
    # (the same expressions as geometry.chamber_volumes, vane_length, kinematic_ratio, … each
    # of which would compute them again: a sin/cos pair costs ~10 ns)
    eps, sn, cs, root = trig(theta, rr, rc)
    gam = _gamma(eps, sn, rc)
    v_s, dv_s, v_d, dv_d = _chamber_volumes(theta, eps, sn, cs, root, gam, rr, rc, length, P[PARAM.TV], P[PARAM.V0])
    rrc = root - eps * cs  # geometry.vane_length
    k = _kinematic_ratio(eps, cs, root)
    kp = _kinematic_ratio_derivative(eps, sn, cs, root)

    # the inlet port's upstream state: the reservoir, or the supply line's plenum (physics.supply;
    # its properties in st_s before the chamber's overwrite them)
    supply = a_sup > 0.0
    p_up, t_up, h_up = p_res, t_res, h_in
    cv_pl = 0.0
    tdpdt_pl = 0.0
    if supply:
        fluid.props_at(grid, props, m_pl / v_pl, t_pl, st_s)
        p_up, t_up, h_up = st_s[fluid.IP], t_pl, st_s[fluid.IH]
        cv_pl, tdpdt_pl = st_s[fluid.ICV], st_s[fluid.ITDPDT]

    # chamber states
    fluid.props_at(grid, props, m_s / v_s, t_s, st_s)
    fluid.props_at(grid, props, m_d / v_d, t_d, st_d)
    p_s, h_s, cv_s, tdpdt_s = st_s[fluid.IP], st_s[fluid.IH], st_s[fluid.ICV], st_s[fluid.ITDPDT]
    p_d, h_d, cv_d, tdpdt_d = st_d[fluid.IP], st_d[fluid.IH], st_d[fluid.ICV], st_d[fluid.ITDPDT]

    # flows (kg/s): inlet → s, d → outlet, s → d
    a_in = P[PARAM.AIN] * ramp(theta, P[PARAM.THIO], P[PARAM.THIC], P[PARAM.RAMP])
    a_out = P[PARAM.AD] * ramp(theta, 0.0, TWO_PI, P[PARAM.RAMP])
    m_in = nozzle_flow(a_in, p_up, t_up, p_s, t_s)
    m_out = nozzle_flow(a_out, p_d, t_d, P[PARAM.POUT], P[PARAM.TOUT])
    kind = int(P[PARAM.LEAK])
    # the direction of each flow (its sign): down its pressure difference, or as held
    fwd_in = forward(lock, LOCK.INLET, p_up >= p_s)
    fwd_out = forward(lock, LOCK.OUTLET, p_d >= P[PARAM.POUT])
    fwd_leak = forward(lock, LOCK.LEAK, p_s >= p_d)
    heat = int(P[PARAM.HT]) == SWITCH.ON
    # both chambers' μ, k once, for the leakage and the heat transfer
    mu_s, kg_s = fluid.transport_at(transport, t_s)
    mu_d, kg_d = fluid.transport_at(transport, t_d)
    mu_leak = (mu_s if fwd_leak else mu_d) if kind == LEAK.FANNO else 0.0
    m_leak = internal_leakage(kind, p_s, t_s, p_d, t_d, rrc - rr, length, P[PARAM.TV], P[PARAM.GAPR], P[PARAM.GAPE],
                              P[PARAM.LTAN], P[PARAM.CDLEAK], mu_leak)  # fmt: skip

    # heat (W)
    q_s = 0.0
    q_d = 0.0
    if heat:
        a_s, a_d = _chamber_wall_areas(theta, gam, rrc, v_s, v_d, rr, rc, length)
        r_mean = 0.5 * (rr + rc)
        cp_s = cv_s * fluid.KAPPA_AIR
        cp_d = cv_d * fluid.KAPPA_AIR
        q_s = heat_flow(m_s / v_s, t_s, v_s, a_s, w, t_wall, mu_s, kg_s, r_mean, cp_s)
        q_d = heat_flow(m_d / v_d, t_d, v_d, a_d, w, t_wall, mu_d, kg_d, r_mean, cp_d)

    # energy balances (Σ ṁ_in (h_in − h) over inflows only)
    ex_s = 0.0
    ex_d = 0.0
    if fwd_in:
        ex_s += m_in * (h_up - h_s)
    if fwd_leak:
        ex_d += m_leak * (h_s - h_d)
    else:
        ex_s += -m_leak * (h_d - h_s)
    if not fwd_out:
        ex_d += -m_out * (h_out - h_d)
    dm_s = m_in - m_leak
    dm_d = m_leak - m_out
    dt_s = temperature_rate(m_s, v_s, cv_s, tdpdt_s, dv_s * w, dm_s, q_s, ex_s)
    dt_d = temperature_rate(m_d, v_d, cv_d, tdpdt_d, dv_d * w, dm_d, q_d, ex_d)
    dm_pl = 0.0
    dt_pl = 0.0
    if supply:
        _, dm_pl, dt_pl = plenum_rates(a_sup, p_res, t_res, h_in, m_pl, v_pl, p_up, t_pl, h_up, cv_pl, tdpdt_pl,
                                       m_in, fwd_in, h_s)  # fmt: skip

    # torques (N·m) and dynamics; Eq. 21: the gas acts on the vane, i.e. on the rotor.
    # The chambers' p dV work (w_ind) plus the slot back space's: the vane leaves in the back
    # space the volume t l dR_rc it takes from the chambers (docs/model.md §5), so the vane
    # term is −(p_s + p_d − 2 p_back)(t l / 2) dR_rc/dθ. Over a revolution it does no work.
    w_ind = p_s * dv_s + p_d * dv_d
    m_g = w_ind + P[PARAM.PBACK] * P[PARAM.TV] * length * _vane_length_derivative(eps, sn, cs, root)
    m_f = friction_torque(m_g, w, P[PARAM.XI], P[PARAM.ZETA], int(P[PARAM.FRICTION]) == FRICTION.PAPER)
    type2 = int(P[PARAM.VARIANT]) == VARIANT.II
    constant_speed = int(P[PARAM.LOAD]) == LOAD.CONSTANT_SPEED
    coupled = int(P[PARAM.COUPLED]) == SWITCH.ON
    clear, k_t, c_t, k_c, zeta_c = P[PARAM.CLEAR], P[PARAM.KT], P[PARAM.CT], P[PARAM.KC], P[PARAM.ZETAC]
    hc_a, sqz, h_min = P[PARAM.HCA], P[PARAM.SQZ], P[PARAM.HMIN]
    p_impact = 0.0
    p_squeeze = 0.0
    psi_dot = 0.0
    alpha_m = 0.0
    motor_load = 0.0
    # (the motor's coefficients are taken from P in each branch and used there on its main
    # line, and P is read once after the branches: refcount pruning, see the top)
    if clear > 0.0:
        coeffs = P[PARAM.A1 : PARAM.A1 + N_MOTOR]
        motor_m = motor_torque(w_m, w_0, coeffs)  # used if coupled
        w_shaft = w_c if type2 else w
        coupling = k_t * psi + c_t * (w_shaft - w_m) if coupled else 0.0
        alpha, alpha_c, load_shaft, load_theta, contact, phi_dot, p_impact, p_squeeze = clearance_dynamics_losses(
            theta, m_g - m_f, w, phi, w_c, rr, rc, rrc, k, i_r, i_c, type2,
            constant_speed, coeffs, w_0, clear, k_c, zeta_c, coupled, coupling, hc_a, sqz, h_min,
        )  # fmt: skip
        if coupled:  # the motor rotor behind the coupling: J_m ω̇_m = T − (−M_m(ω_m))
            motor_load = -motor_m
            alpha_m = (coupling - motor_load) / j_m
            psi_dot = w_shaft - w_m
    else:
        coeffs = P[PARAM.A1 : PARAM.A1 + N_MOTOR]
        alpha, alpha_c, load_shaft, load_theta = rigid_dynamics(
            m_g - m_f, w, k, kp, i_r, i_c, type2, constant_speed, coeffs, w_0)  # fmt: skip
        contact = 0.0
        phi_dot = 0.0

    inv_w = 1.0 / w
    dy[STATE.MS] = dm_s * inv_w
    dy[STATE.TS] = dt_s * inv_w
    dy[STATE.MD] = dm_d * inv_w
    dy[STATE.TD] = dt_d * inv_w
    dy[STATE.W] = alpha * inv_w
    dy[STATE.PHI] = phi_dot * inv_w
    dy[STATE.WC] = alpha_c * inv_w
    dy[STATE.PSI] = psi_dot * inv_w
    dy[STATE.WM] = alpha_m * inv_w
    dy[STATE.PM] = dm_pl * inv_w
    dy[STATE.PT] = dt_pl * inv_w
    dy[STATE.T] = inv_w
    dy[STATE.M_IN] = m_in * inv_w
    dy[STATE.M_OUT] = m_out * inv_w
    dy[STATE.H_IN] = m_in * (h_up if fwd_in else h_s) * inv_w
    dy[STATE.H_OUT] = m_out * (h_d if fwd_out else h_out) * inv_w
    dy[STATE.W_GAS] = w_ind  # the chambers' indicated work (the first law's W)
    dy[STATE.Q] = (q_s + q_d) * inv_w
    dy[STATE.W_FRIC] = m_f
    dy[STATE.W_LOAD] = load_theta
    dy[STATE.M_LEAK] = m_leak * inv_w
    dy[STATE.W_IMPACT] = p_impact * inv_w
    dy[STATE.W_SQUEEZE] = p_squeeze * inv_w

    aux[AUX.PS] = p_s
    aux[AUX.PD] = p_d
    aux[AUX.VS] = v_s
    aux[AUX.VD] = v_d
    aux[AUX.MG] = m_g
    aux[AUX.MF] = m_f
    # the transducer between expander and motor carries the motor's torque plus what
    # accelerates the motor rotor: T = J_m ω̇ − M_m (zero extra at constant speed). Rigidly
    # coupled (rigid vane): ω̇ of the shaft; through the coupling: T is the coupling's torque.
    j_m_alpha = P[PARAM.JM] * (alpha_c if type2 else alpha)
    if coupled:  # (set only with a slot clearance, solver.Setup)
        aux[AUX.LOAD] = load_shaft
        aux[AUX.MOTOR] = motor_load
    else:
        aux[AUX.LOAD] = load_shaft + j_m_alpha
        aux[AUX.MOTOR] = load_shaft
    aux[AUX.ALPHA] = alpha
    aux[AUX.K] = k
    aux[AUX.KP] = kp
    aux[AUX.MIN] = m_in
    aux[AUX.MOUT] = m_out
    aux[AUX.MLEAK] = m_leak
    aux[AUX.QS] = q_s
    aux[AUX.QD] = q_d
    aux[AUX.ALPHA_C] = alpha_c
    aux[AUX.FC] = contact
    aux[AUX.PUP] = p_up
