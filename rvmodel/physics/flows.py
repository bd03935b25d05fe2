"""Mass flows: port nozzles, port area schedules and internal leakage (paper §2.2, docs/model.md §2, §4).

All flows in kg/s, pressures in Pa, temperatures in K, areas in m², angles in rad.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from .._jit import inline_jit, jit
from .fluid import KAPPA_AIR, R_AIR

#: The internal leakage models, as integer codes (``LEAK.FANNO == 1``): a namedtuple, which
#: numba freezes to constants. ``rvmodel.numerics.layout`` re-exports it for the parameter
#: vector.
LEAK = namedtuple("LEAK", ["NONE", "FANNO", "NOZZLE"])(0, 1, 2)

#: Pressure ratio above which the nozzle law is replaced by a linear law in Δp (docs/model.md §9).
R_LINEAR = 0.9999
_K = KAPPA_AIR
R_CRIT = (2.0 / (_K + 1.0)) ** (_K / (_K - 1.0))
_C_NOZZLE = 2.0 * _K / ((_K - 1.0) * R_AIR)
_PSI_LIN = R_LINEAR ** (2.0 / _K) - R_LINEAR ** ((_K + 1.0) / _K)
#: Choked mass flux per p_u/√T_u: √(κ/R) (2/(κ+1))^((κ+1)/(2(κ−1))), in kg K^½/(N s).
C_CHOKED = np.sqrt(_K / R_AIR) * (2.0 / (_K + 1.0)) ** ((_K + 1.0) / (2.0 * (_K - 1.0)))


@inline_jit
def _nozzle_forward(area, p_u, t_u, p_d):
    """Isentropic compressible nozzle flow p_u → p_d ≥ 0 (kg/s), choked or unchoked."""
    r = p_d / p_u
    if r <= R_CRIT:
        return area * p_u * C_CHOKED / np.sqrt(t_u)
    if r > R_LINEAR:
        # Regularised below a tiny Δp: ṁ = ṁ(R_LINEAR) g(x), x = (1 − r)/(1 − R_LINEAR),
        # g = x(3 − x)/2 matches the nozzle law's value and slope at R_LINEAR (where
        # d ln ṁ / d ln(1 − r) = ½) and has a finite slope at Δp = 0. A kink here would
        # make the step control reject steps wherever a port flow passes through it.
        m_lin = area * p_u * np.sqrt(_C_NOZZLE / t_u * _PSI_LIN)
        x = (1.0 - r) / (1.0 - R_LINEAR)
        return m_lin * 0.5 * x * (3.0 - x)
    x = r ** (1.0 / _K)  # psi = r^(2/κ) − r^((κ+1)/κ) = x² − r x
    return area * p_u * np.sqrt(_C_NOZZLE / t_u * (x * x - r * x))


@inline_jit
def nozzle_flow(area, p1, t1, p2, t2):
    """Signed isentropic nozzle flow from side 1 to side 2 (kg/s); backflow is negative.

    ṁ = A p_u √(2κ/((κ−1) R T_u) (r^{2/κ} − r^{(κ+1)/κ})), r = max(p_d/p_u, r_crit),
    with the upstream state upstream and a smooth regularisation for p_d/p_u > 0.9999 so
    that dṁ/dp stays finite at Δp = 0 (docs/model.md §4, §9).

    Parameters
    ----------
    area : float, m² (effective, i.e. including any discharge coefficient)
    p1, p2 : float, Pa
    t1, t2 : float, K
    """
    if area <= 0.0:
        return 0.0
    if p1 >= p2:
        return _nozzle_forward(area, p1, t1, p2)
    return -_nozzle_forward(area, p2, t2, p1)


@jit
def ramp(x, open_at, close_at, width):
    """Trapezoidal opening fraction in [0, 1]: clip(min((x−open)/Δ, (close−x)/Δ), 0, 1)."""
    f = min((x - open_at) / width, (close_at - x) / width)
    if f < 0.0:
        return 0.0
    if f > 1.0:
        return 1.0
    return f


#: Reynolds number where 24/Re = 0.079 Re^(−1/4) (laminar and Blasius friction agree).
RE_CROSS = (24.0 / 0.079) ** (4.0 / 3.0)


@inline_jit
def channel_flow(p1, t1, p2, t2, gap, width, length, mu):
    """Signed leakage through a narrow channel from side 1 to 2 (kg/s): Fanno-type flow.

    Friction-dominated compressible (isothermal Fanno) flow in a plane channel of gap δ,
    hydraulic diameter D_h = 2δ, width w and length L: p_u² − p_d² = G² R T 4 f L / D_h
    with the Fanning factor f = max(24/Re, 0.079 Re^(−1/4)) (laminar / Blasius), G the mass
    flux. The laminar branch is plane Poiseuille flow, ṁ = w δ³ (p_u² − p_d²)/(24 μ L R T).
    The result is capped at the choked isentropic flow through the gap area w δ (short
    channels). Simplification of the full Fanno solution (no kinetic-energy term, T = T_u).

    Parameters
    ----------
    gap, width, length : float, m
    mu : float, Pa s (dynamic viscosity)
    """
    if gap <= 0.0 or width <= 0.0:
        return 0.0
    sign = 1.0
    pu, tu, pd = p1, t1, p2
    if p2 > p1:
        sign = -1.0
        pu, tu, pd = p2, t2, p1
    dp2 = pu * pu - pd * pd
    dh = 2.0 * gap
    area = gap * width
    g = gap * gap * dp2 / (24.0 * mu * length * R_AIR * tu)  # laminar
    if g * dh / mu > RE_CROSS:
        # Blasius: G^(7/4) = dp2 D_h^(5/4) / (4 · 0.079 R T L μ^(1/4)); it has the larger
        # friction factor exactly when the laminar flux's Re exceeds RE_CROSS
        # dh^1.25 as dh·√√dh and μ^0.25 as √√μ: two sqrt instead of two pow
        g_turb = (dp2 * (dh * np.sqrt(np.sqrt(dh))) / (4.0 * 0.079 * R_AIR * tu * length * np.sqrt(np.sqrt(mu)))) ** (
            1.0 / 1.75
        )
        g = min(g, g_turb)
    g_choke = pu * C_CHOKED / np.sqrt(tu)
    return sign * min(g, g_choke) * area


@jit
def tangency_seal_length(gap, r_rotor, r_cyl):
    """Equivalent channel length (m) of the rotor–cylinder tangency gap.

    The gap between the two circles near the tangency line is h(x) ≈ δ + x²/(2R_eq),
    1/R_eq = 1/R_r − 1/R_c. The laminar resistance ∫dx/h³ equals that of a uniform channel
    of gap δ and length L_eq = (3π/8) √(2 R_eq δ). (Derived here; the paper gives no value.)
    """
    r_eq = 1.0 / (1.0 / r_rotor - 1.0 / r_cyl)
    return 3.0 * np.pi / 8.0 * np.sqrt(2.0 * r_eq * max(gap, 1e-9))


@inline_jit
def internal_leakage(kind, p_s, t_s, p_d, t_d, vane_out, length, vane_thickness, gap_r, gap_e, seal_length, cd, mu):
    """Internal leakage suction → discharge (kg/s; negative back), paper §2.2.

    Paths: the rotor–cylinder tangency gap (gap δ_r, width l, equivalent length
    ``seal_length`` from the gap shape, :func:`tangency_seal_length`) and the two vane
    end-face gaps (gap δ_e, width R_rc − R_r = ``vane_out``, length the vane thickness).
    Rotor end faces are not modelled separately (their path is long). ``kind`` (layout.LEAK): NONE,
    FANNO, Fanno-type channel flow (:func:`channel_flow`), or NOZZLE, an isentropic nozzle through the gap
    areas with flow coefficient ``cd``.

    Parameters: pressures in Pa, temperatures in K, lengths in m, ``mu`` in Pa s.
    """
    if kind == LEAK.NONE:
        return 0.0
    if kind == LEAK.NOZZLE:
        return nozzle_flow(cd * (gap_r * length + 2.0 * gap_e * vane_out), p_s, t_s, p_d, t_d)
    m = channel_flow(p_s, t_s, p_d, t_d, gap_r, length, seal_length, mu)
    return m + 2.0 * channel_flow(p_s, t_s, p_d, t_d, gap_e, vane_out, vane_thickness, mu)
