"""Heat transfer between the gas and the chamber walls (paper §2.2: Liu and Zhou correlation)."""

from __future__ import annotations

from .._jit import jit


@jit
def heat_flow(rho, T, volume, wall_area, omega, t_wall, mu, k_gas, r_mean, cp):
    """Heat flow into the gas, Q̇ = h A_wall (T_wall − T) (W).

    h = 0.025 (k/D_h) Re^0.8 Pr^0.4 (1 + 1.77 D_h / r̄)   (Liu & Zhou, as used in
    rolling-piston simulators), D_h = 4V/A_wall, characteristic velocity u = ω D_h/2,
    Re = ρ u D_h/μ, Pr = c_p μ/k. The original correlation paper was not at hand
    (docs/model.md §4): the form is taken as restated there.

    Parameters
    ----------
    rho : float, kg/m³      T : float, K        volume : float, m³     wall_area : float, m²
    omega : float, rad/s    t_wall : float, K   mu : float, Pa s       k_gas : float, W/(m K)
    r_mean : float, m (mean radius (R_c + R_r)/2)                      cp : float, J/(kg K)
    """
    if wall_area <= 0.0 or volume <= 0.0:
        return 0.0
    dh = 4.0 * volume / wall_area
    u = abs(omega) * dh / 2.0
    re = rho * u * dh / mu
    pr = cp * mu / k_gas
    # Re^0.8 Pr^0.4 as (Re² Pr)^0.4: one pow instead of two (a pow costs ~10-20 ns)
    h = 0.025 * (k_gas / dh) * (re * re * pr) ** 0.4 * (1.0 + 1.77 * dh / r_mean)
    return h * wall_area * (t_wall - T)
