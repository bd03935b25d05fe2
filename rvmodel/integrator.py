"""A compiled, adaptive, linearly implicit (Rosenbrock) integrator for one revolution.

The chamber equations are stiff where a small volume meets an open port (the newborn
pocket near θ = 0, the discharge chamber near 2π) and the motor load couples the speed
stiffly: explicit fixed steps blow up there (PHYSICS.md §9). ROS2 (Verwer, Spee, Blom,
Hundsdorfer 1999, SIAM J. Sci. Comput. 20, 1456) is second order and L-stable; its
Jacobian is taken by finite differences over the few states the right-hand side depends
on (and reused for a few steps), with the crank angle appended so that the explicit
θ-dependence (ports, volumes) is treated exactly as in the autonomous form. Linear
invariants (the mass books) are kept to round-off. The step is controlled by the embedded
first-order solution and clipped to the output grid so that every output angle is a step
end (no interpolation).

scipy's LSODA on the same right-hand side is the slow reference (tests/test_reference.py).
"""

from __future__ import annotations

import numpy as np

from ._jit import jit
from .cancel import STATUS_CANCELLED
from .contact import KNOCK_SPEED_MIN
from .kernel import N_AUX, N_DYN, N_DYN_RIGID, N_STATE, X_FC, X_LOAD, contact_state, rhs

GAMMA = 1.0 + 1.0 / np.sqrt(2.0)
ND1 = N_DYN + 1  # dynamic states plus the crank angle
N_POSITIVE = 5  # m_s, T_s, m_d, T_d and ω must stay positive
#: Accepted steps a Jacobian is kept for. ROS2 is a W-method (order 2 for any matrix in
#: place of the Jacobian, Verwer et al. 1999), so reuse costs no order; a rejected step
#: refreshes it.
JAC_REUSE = 3
#: Steps with a fresh Jacobian each after a step that failed with a reused one (where the
#: Jacobian changes fast, e.g. a port flow through Δp ≈ 0).
NO_REUSE_AFTER_FAIL = 20


@jit
def _lu_solve(a, b, n):
    """Solve a x = b in place (b), Gaussian elimination with partial pivoting; a is overwritten."""
    for c in range(n):
        piv = c
        big = abs(a[c, c])
        for r in range(c + 1, n):
            if abs(a[r, c]) > big:
                big = abs(a[r, c])
                piv = r
        if piv != c:
            for j in range(n):
                tmp = a[c, j]
                a[c, j] = a[piv, j]
                a[piv, j] = tmp
            tmp = b[c]
            b[c] = b[piv]
            b[piv] = tmp
        d = a[c, c]
        for r in range(c + 1, n):
            f = a[r, c] / d
            if f != 0.0:
                for j in range(c, n):
                    a[r, j] -= f * a[c, j]
                b[r] -= f * b[c]
    for r in range(n - 1, -1, -1):
        s = b[r]
        for j in range(r + 1, n):
            s -= a[r, j] * b[j]
        b[r] = s / a[r, r]


@jit
def _stage(r, jac, gh, k_theta, amat, k_out, nd):
    """k = (I − γhJ)⁻¹ (r + γh J_θ k_θ) for the dynamic block; accumulators explicitly."""
    n = r.shape[0]
    b = np.empty(nd)
    a = amat[:nd, :nd].copy()
    for i in range(nd):
        b[i] = r[i] + gh * jac[i, nd] * k_theta
    _lu_solve(a, b, nd)
    for i in range(nd):
        k_out[i] = b[i]
    for i in range(nd, n):
        s = r[i] + gh * jac[i, nd] * k_theta
        for j in range(nd):
            s += gh * jac[i, j] * b[j]
        k_out[i] = s


@jit
def _jacobian(theta, y, f0, nd, floor, d_theta, P, grid, props, transport, jac, ytmp, f1, aux, st_s, st_d):
    """Forward-difference Jacobian of dy/dθ over the nd dynamic states and θ (last column)."""
    n = y.shape[0]
    for c in range(nd + 1):
        ytmp[:] = y
        if c < nd:
            dlt = 1e-7 * max(abs(y[c]), floor[c])
            ytmp[c] += dlt
            rhs(theta, ytmp, P, grid, props, transport, f1, aux, st_s, st_d)
        else:
            dlt = 1e-7 * max(d_theta, 1e-3)
            rhs(theta + dlt, ytmp, P, grid, props, transport, f1, aux, st_s, st_d)
        for i in range(n):
            jac[i, c] = (f1[i] - f0[i]) / dlt


@jit
def integrate(
    y0, theta_end, n_out, P, grid, props, transport, rtol, floor, nd, h_init, out_y, out_aux, events, cancel
):
    """Integrate dy/dθ from θ = 0 to ``theta_end`` (rad), writing n_out + 1 rows.

    Parameters
    ----------
    y0 : (N_STATE,) initial state        floor : (N_DYN,) magnitude floors of the error scale
    nd : number of leading states the right-hand side depends on (N_DYN_RIGID or N_DYN_CLEARANCE)
    rtol : relative tolerance            h_init : first step (rad)
    out_y : (n_out + 1, N_STATE) output  out_aux : (n_out + 1, N_AUX) output
    events : (max_events, 2) output: crank angle (rad) and approach speed (m/s) of each
        vane knock (a contact onset faster than KNOCK_SPEED_MIN; clearance model only)
    cancel : (1,) int64, the flag of a :class:`rvmodel.cancel.CancelToken`: checked between
        steps; when it is not zero the integration stops with status STATUS_CANCELLED

    Returns
    -------
    status : 0 ok, 1 a state left its physical range (m, T, ω ≤ 0), 2 step size underflow,
        3 (STATUS_CANCELLED) stopped on the cancel flag
    n_steps, n_rejected, h : accepted and rejected steps, last step size (rad)
    n_events : knocks found (may exceed the rows of ``events``; the rest are not stored)
    f_max : largest contact force magnitude at any step end (N)
    t_max, t_min : largest and smallest output (load) torque at any step end (N·m): with a
        clearance the torque has spikes between the output angles
    """
    n = N_STATE
    y = y0.copy()
    f0 = np.empty(n)
    f1 = np.empty(n)
    k1 = np.empty(n)
    k2 = np.empty(n)
    ytmp = np.empty(n)
    ynew = np.empty(n)
    aux = np.empty(N_AUX)
    st_s = np.empty(5)
    st_d = np.empty(5)
    jac = np.empty((n, ND1))
    amat = np.empty((N_DYN, N_DYN))
    d_theta = theta_end / n_out
    h = min(h_init, d_theta)
    theta = 0.0
    n_steps = 0
    n_rej = 0
    n_ev = 0
    f_max = 0.0
    knocks = nd > N_DYN_RIGID
    jac_age = JAC_REUSE
    no_reuse = 0
    delta_old, v_old = contact_state(theta, y, P) if knocks else (0.0, 0.0)

    rhs(theta, y, P, grid, props, transport, f0, aux, st_s, st_d)
    t_max = aux[X_LOAD]
    t_min = aux[X_LOAD]
    out_y[0, :] = y
    out_aux[0, :] = aux
    for j in range(1, n_out + 1):
        target = j * d_theta
        while theta < target - 1e-12 * d_theta:
            if h < 1e-12:
                return 2, n_steps, n_rej, h, n_ev, f_max, t_max, t_min
            if cancel[0] != 0:
                return STATUS_CANCELLED, n_steps, n_rej, h, n_ev, f_max, t_max, t_min
            last = False
            if theta + h >= target - 1e-9 * d_theta:
                h = target - theta
                last = True
            if jac_age >= JAC_REUSE or no_reuse > 0:
                _jacobian(
                    theta,
                    y,
                    f0,
                    nd,
                    floor,
                    d_theta,
                    P,
                    grid,
                    props,
                    transport,
                    jac,
                    ytmp,
                    f1,
                    aux,
                    st_s,
                    st_d,
                )
                jac_age = 0
                no_reuse = max(no_reuse - 1, 0)
            accepted = False
            rejected = False
            while not accepted:
                gh = GAMMA * h
                for i in range(nd):
                    for c in range(nd):
                        amat[i, c] = -gh * jac[i, c]
                    amat[i, i] += 1.0
                _stage(f0, jac, gh, 1.0, amat, k1, nd)
                for i in range(n):
                    ytmp[i] = y[i] + h * k1[i]
                ok = True
                for i in range(N_POSITIVE):
                    if not (ytmp[i] > 0.0):
                        ok = False
                if ok:
                    rhs(theta + h, ytmp, P, grid, props, transport, f1, aux, st_s, st_d)
                    for i in range(n):
                        f1[i] -= 2.0 * k1[i]
                    _stage(f1, jac, gh, -1.0, amat, k2, nd)
                    err = 0.0
                    for i in range(n):
                        ynew[i] = y[i] + 1.5 * h * k1[i] + 0.5 * h * k2[i]
                    for i in range(nd):
                        if i < N_POSITIVE and not (ynew[i] > 0.0):
                            ok = False
                        sc = rtol * (max(abs(y[i]), abs(ynew[i])) + floor[i])
                        e = 0.5 * h * (k1[i] + k2[i]) / sc  # y_2 − y_1, the embedded estimate
                        err += e * e
                    err = np.sqrt(err / nd)
                    if not np.isfinite(err):
                        ok = False
                if ok and err <= 1.0:
                    accepted = True
                    jac_age += 1
                    theta = target if last else theta + h
                    y[:] = ynew
                    n_steps += 1
                    fac = 0.9 / np.sqrt(max(err, 1e-10))
                    # no growth right after a rejection (Hairer & Wanner II, §IV.8), else ≤ 4×
                    h_next = h * min(1.0 if rejected else 4.0, max(0.25, fac))
                else:
                    n_rej += 1
                    rejected = True
                    h = h * (0.25 if not ok else max(0.2, 0.9 / np.sqrt(err)))
                    last = False
                    if jac_age > 0:  # a stale Jacobian may be the cause: refresh it, and keep it fresh a while
                        no_reuse = NO_REUSE_AFTER_FAIL
                        _jacobian(theta, y, f0, nd, floor, d_theta, P, grid, props, transport, jac, ytmp, f1, aux,
                                  st_s, st_d)  # fmt: skip
                        jac_age = 0
                    if h < 1e-12:
                        return (1 if not ok else 2), n_steps, n_rej, h, n_ev, f_max, t_max, t_min
            rhs(theta, y, P, grid, props, transport, f0, aux, st_s, st_d)
            t_max = max(t_max, aux[X_LOAD])
            t_min = min(t_min, aux[X_LOAD])
            if knocks:
                f_max = max(f_max, abs(aux[X_FC]))
                delta, v = contact_state(theta, y, P)
                if delta_old <= 0.0 < delta and max(v, v_old) > KNOCK_SPEED_MIN:
                    if n_ev < events.shape[0]:
                        events[n_ev, 0] = theta
                        events[n_ev, 1] = max(v, v_old)
                    n_ev += 1
                delta_old, v_old = delta, v
            h = min(h_next, d_theta)
        out_y[j, :] = y
        out_aux[j, :] = aux
    return 0, n_steps, n_rej, h, n_ev, f_max, t_max, t_min
