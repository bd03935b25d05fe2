"""Mass and energy balance of one chamber in (m, T) (paper §2.2, Eq. 1-10; docs/model.md §3)."""

from __future__ import annotations

from .._jit import jit


@jit
def temperature_rate(m, volume, cv, t_dpdt, v_dot, m_dot, q_dot, inflow_enthalpy_excess):
    """dT/dt (K/s) of a homogeneous control volume.

    m c_v dT/dt = Q̇ + Σ ṁ_in (h_in − h) − T (∂p/∂T)_ρ (dV/dt − v dm/dt),  v = V/m.

    This is the paper's energy balance (Eq. 1) rewritten with the state (T, ρ = m/V), the
    form of established positive-displacement simulators; it avoids the circular dp/dt of
    Eq. 9. (The paper's Eq. 8 denominator should read m ∂h/∂p|_ρ − V; the printed
    subscript is a typo; this form does not need it.) For an ideal gas T(∂p/∂T)_ρ = p.
    Kinetic and potential energy of the gas are neglected (below 0.1 % here). Outflows
    leave at the chamber enthalpy and so do not appear in the Σ.

    Parameters
    ----------
    m : float, kg             volume : float, m³           cv : float, J/(kg K)
    t_dpdt : float, Pa        (T (∂p/∂T)_ρ at the chamber state)
    v_dot : float, m³/s       (dV/dt)
    m_dot : float, kg/s       (net dm/dt)
    q_dot : float, W          (heat into the gas)
    inflow_enthalpy_excess : float, W   (Σ over inflows of ṁ_in (h_in − h))
    """
    return (q_dot + inflow_enthalpy_excess - t_dpdt * (v_dot - volume / m * m_dot)) / (m * cv)
