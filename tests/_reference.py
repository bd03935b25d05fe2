"""Reference solutions for tests/test_reference.py: the ideal cycle in closed form, and a slow,
tight-tolerance scipy integration of the model's own right-hand side (docs/model.md §8, §9)."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

import rvmodel
from rvmodel.numerics import kernel as K
from rvmodel.numerics.layout import N_AUX, N_DYN_RIGID, N_STATE, STATE
from rvmodel.parameters import P_ATM_BAR
from rvmodel.physics import fluid, geometry
from rvmodel.solver import Setup


def ideal_cycle_work(p: rvmodel.Parameters, cutoff_deg: float | None = None):
    """Indicated work per revolution (J) of the ideal cycle of one pocket, with the model's volumes.

    The pocket is born at the inlet state in V₀ (θ = 0), fills at p_in to V₁ = V_s(θ_ic), expands
    isentropically to V₂ = V_s(2π), blows down (or fills up) to p_out at constant volume when the
    discharge port opens at the start of the next revolution, and is pushed out at p_out until the
    discharge chamber closes at V_d(2π) = V₀. Both chambers at one θ together make the pocket's
    cycle, so per revolution

        W = p_in (V₁ − V₀) + (p_in V₁ − p₂ V₂)/(κ − 1) − p_out (V₂ − V₀),   p₂ = p_in (V₁/V₂)^κ.

    Returns (W, V₁, V₂, p₂) in SI units.
    """
    mm = 1e-3
    args = (p.rotor_radius_mm * mm, p.cylinder_radius_mm * mm, p.chamber_length_mm * mm, p.vane_thickness_mm * mm,
            p.dead_volume_cm3 * 1e-6)  # fmt: skip
    th = np.radians(p.inlet_cutoff_deg if cutoff_deg is None else cutoff_deg)
    v0 = p.dead_volume_cm3 * 1e-6
    v1 = float(geometry.chamber_volumes(th, *args)[0])
    v2 = float(geometry.chamber_volumes(2.0 * np.pi, *args)[0])
    k = fluid.KAPPA_AIR
    p_in = (P_ATM_BAR + p.inlet_pressure_bar_g) * 1e5
    p_out = p.outlet_pressure_bar * 1e5
    p2 = p_in * (v1 / v2) ** k
    w = p_in * (v1 - v0) + (p_in * v1 - p2 * v2) / (k - 1.0) - p_out * (v2 - v0)
    return w, v1, v2, p2


def fast_last_revolution(p: rvmodel.Parameters):
    """Run simulate(p) and return its last revolution from the public record ``res.run``.

    Returns (result, setup, y0, P, out_y, out_aux): the solver's set-up rebuilt from the
    revolution's parameters (``Setup(run.parameters)``), the state at the start of the last
    revolution, the parameter vector it was integrated with (including the motor's
    zero-torque speed the controller chose) and its 1° rows.
    """
    res = rvmodel.simulate(p)
    run = res.run
    return res, Setup(run.parameters), run.y0.copy(), run.P.copy(), run.y, run.aux


def reference_revolution(s, y0, P, method="LSODA", rtol=1e-8, n_out=360, scale=None):
    """Integrate the same compiled right-hand side (kernel.rhs) with scipy over one revolution.

    Returns (theta, Y (n_out+1, N_STATE), AUX (n_out+1, N_AUX), nfev).
    """
    grid, props, transport = s.tab.grid, s.tab.props, s.tab.transport
    dy = np.empty(N_STATE)
    aux = np.empty(N_AUX)
    st_s = np.empty(fluid.NQ)
    st_d = np.empty(fluid.NQ)

    def f(theta, y):
        y = np.ascontiguousarray(y, dtype=float)
        K.rhs(float(theta), y, P, grid, props, transport, dy, aux, st_s, st_d, K.FREE)
        return dy.copy()

    theta = np.linspace(0.0, 2.0 * np.pi, n_out + 1)
    if scale is None:
        scale = np.abs(y0)
    scale = np.maximum(np.abs(scale), 1e-30)
    atol = 1e-3 * rtol * scale
    atol[N_DYN_RIGID : STATE.T] = 1e-12  # unused states in the rigid model (φ, ω_c are accumulators here)
    sol = solve_ivp(f, (0.0, 2.0 * np.pi), y0, method=method, rtol=rtol, atol=atol, t_eval=theta,
                    first_step=1e-6)  # fmt: skip
    if not sol.success:
        raise RuntimeError(f"reference integration failed: {sol.message}")
    Y = sol.y.T
    AUX = np.empty((theta.size, N_AUX))
    for i, (th, y) in enumerate(zip(theta, Y, strict=True)):
        f(th, y)
        AUX[i] = aux
    return theta, Y, AUX, sol.nfev
