"""The rig's supply line: a restriction and a plenum between the reservoir and the inlet port
(docs/model.md §4; beyond the paper, optional, off by default).

The paper feeds the inlet port from a reservoir at the set pressure. On a rig the air comes
through a regulator, a hose and a manifold: a restriction (effective area A_sup, m²) into a
volume (V_pl, m³) that the inlet port draws from. The plenum is a third control volume
(mass m_pl, temperature T_pl; adiabatic, rigid), with the chambers' balance
(physics.chambers.temperature_rate with dV/dt = 0, Q̇ = 0):

    dm_pl/dt = ṁ_sup − ṁ_port,
    m_pl c_v dT_pl/dt = Σ ṁ_in (h_in − h_pl) + T (∂p/∂T)_ρ v dm_pl/dt,

ṁ_sup the nozzle flow reservoir → plenum (physics.flows.nozzle_flow), ṁ_port the inlet port's
flow (back into the plenum where negative, carrying the suction chamber's enthalpy). The
plenum pressure sags while the port is open, the more the larger the mass flow: a rig effect
that grows with speed and pressure. Without the supply line (A_sup = 0 in the parameter
vector, ``supply_line = False``) the port is fed at the reservoir state, the earlier model.
"""

from __future__ import annotations

from .._jit import inline_jit
from .chambers import temperature_rate
from .flows import nozzle_flow


@inline_jit
def plenum_rates(area, p_res, t_res, h_res, m_pl, v_pl, p_pl, t_pl, h_pl, cv_pl, tdpdt_pl, m_port, port_forward, h_s):
    """Supply flow ṁ_sup (kg/s) and the plenum's dm/dt (kg/s) and dT/dt (K/s).

    Parameters
    ----------
    area : m², the restriction's effective area       p_res, t_res, h_res : Pa, K, J/kg (reservoir)
    m_pl : kg, v_pl : m³, p_pl : Pa, t_pl : K, h_pl : J/kg, cv_pl : J/(kg K), tdpdt_pl : Pa (plenum)
    m_port : kg/s, the inlet port's flow plenum → suction chamber (negative: backflow)
    port_forward : whether the port's flow counts as forward (the kernel's lock)
    h_s : J/kg, the suction chamber's enthalpy (carried by a backflow)
    """
    m_sup = nozzle_flow(area, p_res, t_res, p_pl, t_pl)
    excess = 0.0
    if m_sup > 0.0:
        excess += m_sup * (h_res - h_pl)
    if not port_forward:
        excess += -m_port * (h_s - h_pl)
    dm = m_sup - m_port
    return m_sup, dm, temperature_rate(m_pl, v_pl, cv_pl, tdpdt_pl, 0.0, dm, 0.0, excess)
