"""The right-hand side of the expander's equations in crank angle: d/dθ = (1/ω) d/dt.

The state vector (index names below) holds the two chambers, the rotor speed, the time
and running integrals used for the mass and energy books. Parameters travel as one float
array ``P`` (indices below) so that the compiled code takes plain arrays; the solver
builds it from :class:`rvmodel.Parameters` in SI units.
"""

from __future__ import annotations

from . import fluid
from ._jit import jit
from .chambers import temperature_rate
from .dynamics import clearance_dynamics, rigid_dynamics, slot_displacement
from .flows import internal_leakage, nozzle_flow, ramp
from .geometry import (
    TWO_PI,
    chamber_volumes,
    chamber_wall_areas,
    kinematic_ratio,
    kinematic_ratio_derivative,
    vane_length,
    vane_length_derivative,
)
from .heat import heat_flow
from .loads import friction_torque, motor_torque

# --- state vector --------------------------------------------------------------------
# chambers (kg, K), rotor speed ω (rad/s), cylinder mismatch φ = θ_c − (θ − γ) (rad) and
# cylinder speed ω_c (rad/s) (both used only with a slot clearance), the twist ψ (rad) of the
# transducer coupling and the motor rotor's speed ω_m (rad/s) (used only with a slot
# clearance and a motor inertia), time (s), then the books.
Y_MS, Y_TS, Y_MD, Y_TD, Y_W, Y_PHI, Y_WC, Y_PSI, Y_WM, Y_T = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
A_MIN, A_MOUT, A_HIN, A_HOUT, A_WGAS, A_Q, A_FRIC, A_LOAD, A_LEAK = 10, 11, 12, 13, 14, 15, 16, 17, 18
N_STATE = 19
#: States the right-hand side depends on (the Jacobian's non-zero columns): the first
#: N_DYN_RIGID for the rigid vane, the first N_DYN_CLEARANCE with a slot clearance.
N_DYN_RIGID = 5
N_DYN_CLEARANCE = 9
N_DYN = N_DYN_CLEARANCE  # the largest

# --- parameter vector ----------------------------------------------------------------
(P_RR, P_RC, P_L, P_TV, P_V0,
 P_AIN, P_THIO, P_THIC, P_AD, P_RAMP,
 P_PIN, P_TIN, P_HIN, P_POUT, P_TOUT, P_HOUT,
 P_LEAK, P_GAPR, P_GAPE, P_CDLEAK, P_LTAN,
 P_HT, P_TWALL,
 P_XI, P_ZETA, P_FSIGNED,
 P_LOADKIND, P_W0,
 P_IR, P_IC, P_VARIANT,
 P_CLEAR, P_KC, P_ZETAC,
 P_JM, P_PBACK, P_COUPLED, P_KT, P_CT) = range(39)  # fmt: skip
P_A1 = 39  # motor coefficients a1..a6 (Eq. 23) in P[P_A1 : P_A1 + 6]
# P_IR, P_IC: the inertias in the equation of motion, with the flywheel and, for the rigid
# vane, the motor rotor J_m (P_JM) folded into the shaft member's; P_JM alone gives the
# transducer torque there. With a slot clearance (P_COUPLED = 1) the motor rotor is its own
# degree of freedom behind the coupling's stiffness P_KT (N m/rad) and damping P_CT (N m s/rad).
N_PARAM = P_A1 + 6

# --- auxiliary outputs ---------------------------------------------------------------
(X_PS, X_PD, X_VS, X_VD, X_MG, X_MF, X_LOAD, X_ALPHA, X_K, X_KP,
 X_MIN, X_MOUT, X_MLEAK, X_QS, X_QD, X_ALPHA_C, X_FC, X_MOTOR) = range(18)  # fmt: skip
N_AUX = 18
# X_LOAD: the torque in the transducer shaft, J_m ω̇_shaft − M_m (what the rig measures,
# PHYSICS.md §5); X_MOTOR: the motor's own torque −M_m.

LEAK_NONE, LEAK_FANNO, LEAK_NOZZLE = 0, 1, 2  # as flows.internal_leakage's kind
LOAD_MOTOR, LOAD_CONSTANT_SPEED = 0, 1


@jit
def contact_state(theta, y, P):
    """Penetration δ = |s| − c (m) and approach speed dδ/dt (m/s) of the vane in its slot."""
    rr, rc = P[P_RR], P[P_RC]
    s_n, s_dot = slot_displacement(theta, y[Y_PHI], y[Y_WC], y[Y_W], rr, rc)
    delta = abs(s_n) - P[P_CLEAR]
    return delta, (s_dot if s_n >= 0.0 else -s_dot)


@jit
def rhs(theta, y, P, grid, props, transport, dy, aux, st_s, st_d):
    """dy/dθ at rotor angle θ (rad, 0..2π of the current revolution) into ``dy``.

    ``aux`` receives pressures, volumes, torques and flows (X_* indices); ``st_s`` and
    ``st_d`` are work arrays (fluid.NQ,) for the two chamber property sets.
    """
    rr, rc, length = P[P_RR], P[P_RC], P[P_L]
    m_s, t_s, m_d, t_d, w = y[Y_MS], y[Y_TS], y[Y_MD], y[Y_TD], y[Y_W]

    # geometry and kinematics
    v_s, dv_s, v_d, dv_d = chamber_volumes(theta, rr, rc, length, P[P_TV], P[P_V0])
    rrc = vane_length(theta, rr, rc)
    k = kinematic_ratio(theta, rr, rc)
    kp = kinematic_ratio_derivative(theta, rr, rc)

    # chamber states
    fluid.props_at(grid, props, m_s / v_s, t_s, st_s)
    fluid.props_at(grid, props, m_d / v_d, t_d, st_d)
    p_s, h_s = st_s[fluid.IP], st_s[fluid.IH]
    p_d, h_d = st_d[fluid.IP], st_d[fluid.IH]

    # flows (kg/s): inlet → s, d → outlet, s → d
    a_in = P[P_AIN] * ramp(theta, P[P_THIO], P[P_THIC], P[P_RAMP])
    a_out = P[P_AD] * ramp(theta, 0.0, TWO_PI, P[P_RAMP])
    m_in = nozzle_flow(a_in, P[P_PIN], P[P_TIN], p_s, t_s)
    m_out = nozzle_flow(a_out, p_d, t_d, P[P_POUT], P[P_TOUT])
    kind = int(P[P_LEAK])
    mu_leak = fluid.transport_at(transport, t_s if p_s >= p_d else t_d)[0] if kind == LEAK_FANNO else 0.0
    m_leak = internal_leakage(kind, p_s, t_s, p_d, t_d, rrc - rr, length, P[P_TV], P[P_GAPR], P[P_GAPE],
                              P[P_LTAN], P[P_CDLEAK], mu_leak)  # fmt: skip

    # heat (W)
    q_s = 0.0
    q_d = 0.0
    if P[P_HT] > 0.0:
        a_s, a_d = chamber_wall_areas(theta, v_s, v_d, rr, rc, length)
        r_mean = 0.5 * (rr + rc)
        mu_s, kg_s = fluid.transport_at(transport, t_s)
        mu_d, kg_d = fluid.transport_at(transport, t_d)
        cp_s = st_s[fluid.ICV] * fluid.KAPPA_AIR
        cp_d = st_d[fluid.ICV] * fluid.KAPPA_AIR
        q_s = heat_flow(m_s / v_s, t_s, v_s, a_s, w, P[P_TWALL], mu_s, kg_s, r_mean, cp_s)
        q_d = heat_flow(m_d / v_d, t_d, v_d, a_d, w, P[P_TWALL], mu_d, kg_d, r_mean, cp_d)

    # energy balances (Σ ṁ_in (h_in − h) over inflows only)
    ex_s = 0.0
    ex_d = 0.0
    if m_in > 0.0:
        ex_s += m_in * (P[P_HIN] - h_s)
    if m_leak < 0.0:
        ex_s += -m_leak * (h_d - h_s)
    else:
        ex_d += m_leak * (h_s - h_d)
    if m_out < 0.0:
        ex_d += -m_out * (P[P_HOUT] - h_d)
    dm_s = m_in - m_leak
    dm_d = m_leak - m_out
    dt_s = temperature_rate(m_s, v_s, st_s[fluid.ICV], st_s[fluid.ITDPDT], dv_s * w, dm_s, q_s, ex_s)
    dt_d = temperature_rate(m_d, v_d, st_d[fluid.ICV], st_d[fluid.ITDPDT], dv_d * w, dm_d, q_d, ex_d)

    # torques (N·m) and dynamics; Eq. 21: the gas acts on the vane, i.e. on the rotor.
    # The chambers' p dV work (w_ind) plus the slot back space's: the vane leaves in the back
    # space the volume t l dR_rc it takes from the chambers (PHYSICS.md §5), so the vane
    # term is −(p_s + p_d − 2 p_back)(t l / 2) dR_rc/dθ. Over a revolution it does no work.
    w_ind = p_s * dv_s + p_d * dv_d
    m_g = w_ind + P[P_PBACK] * P[P_TV] * length * vane_length_derivative(theta, rr, rc)
    m_f = friction_torque(m_g, w, P[P_XI], P[P_ZETA], P[P_FSIGNED] > 0.0)
    type2 = P[P_VARIANT] > 1.5
    constant_speed = int(P[P_LOADKIND]) == LOAD_CONSTANT_SPEED
    coeffs = P[P_A1 : P_A1 + 6]
    coupled = P[P_COUPLED] > 0.0
    psi_dot = 0.0
    alpha_m = 0.0
    if P[P_CLEAR] > 0.0:
        w_shaft = y[Y_WC] if type2 else w
        coupling = P[P_KT] * y[Y_PSI] + P[P_CT] * (w_shaft - y[Y_WM]) if coupled else 0.0
        alpha, alpha_c, load_shaft, load_theta, contact, phi_dot = clearance_dynamics(
            theta, m_g - m_f, w, y[Y_PHI], y[Y_WC], rr, rc, rrc, k, P[P_IR], P[P_IC], type2, constant_speed,
            coeffs, P[P_W0], P[P_CLEAR], P[P_KC], P[P_ZETAC], coupled, coupling,
        )  # fmt: skip
        if coupled:  # the motor rotor behind the coupling: J_m ω̇_m = T − (−M_m(ω_m))
            motor_load = -motor_torque(y[Y_WM], P[P_W0], coeffs)
            alpha_m = (coupling - motor_load) / P[P_JM]
            psi_dot = w_shaft - y[Y_WM]
    else:
        alpha, alpha_c, load_shaft, load_theta = rigid_dynamics(
            m_g - m_f, w, k, kp, P[P_IR], P[P_IC], type2, constant_speed, coeffs, P[P_W0])  # fmt: skip
        contact = 0.0
        phi_dot = 0.0

    inv_w = 1.0 / w
    dy[Y_MS] = dm_s * inv_w
    dy[Y_TS] = dt_s * inv_w
    dy[Y_MD] = dm_d * inv_w
    dy[Y_TD] = dt_d * inv_w
    dy[Y_W] = alpha * inv_w
    dy[Y_PHI] = phi_dot * inv_w
    dy[Y_WC] = alpha_c * inv_w
    dy[Y_PSI] = psi_dot * inv_w
    dy[Y_WM] = alpha_m * inv_w
    dy[Y_T] = inv_w
    dy[A_MIN] = m_in * inv_w
    dy[A_MOUT] = m_out * inv_w
    dy[A_HIN] = m_in * (P[P_HIN] if m_in > 0.0 else h_s) * inv_w
    dy[A_HOUT] = m_out * (h_d if m_out > 0.0 else P[P_HOUT]) * inv_w
    dy[A_WGAS] = w_ind  # the chambers' indicated work (the first law's W)
    dy[A_Q] = (q_s + q_d) * inv_w
    dy[A_FRIC] = m_f
    dy[A_LOAD] = load_theta
    dy[A_LEAK] = m_leak * inv_w

    aux[X_PS] = p_s
    aux[X_PD] = p_d
    aux[X_VS] = v_s
    aux[X_VD] = v_d
    aux[X_MG] = m_g
    aux[X_MF] = m_f
    # the transducer between expander and motor carries the motor's torque plus what
    # accelerates the motor rotor: T = J_m ω̇ − M_m (zero extra at constant speed). Rigidly
    # coupled (rigid vane): ω̇ of the shaft; through the coupling: T is the coupling's torque.
    if coupled and P[P_CLEAR] > 0.0:
        aux[X_LOAD] = load_shaft
        aux[X_MOTOR] = motor_load
    else:
        aux[X_LOAD] = load_shaft + P[P_JM] * (alpha_c if type2 else alpha)
        aux[X_MOTOR] = load_shaft
    aux[X_ALPHA] = alpha
    aux[X_K] = k
    aux[X_KP] = kp
    aux[X_MIN] = m_in
    aux[X_MOUT] = m_out
    aux[X_MLEAK] = m_leak
    aux[X_QS] = q_s
    aux[X_QD] = q_d
    aux[X_ALPHA_C] = alpha_c
    aux[X_FC] = contact
