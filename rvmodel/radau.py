"""A compiled Radau IIA integrator (order 5, 3 stages) for one revolution.

Radau IIA is fully implicit: the three stage values solve the collocation equations by a
simplified Newton iteration, so every stage the right-hand side is evaluated at satisfies
the model's equations to the Newton tolerance. The Rosenbrock methods of ``integrator``
(Rodas4) take their stage values from one linear solve with the Jacobian of the step's
start; where the discharge chamber is nearly empty and in balance with the outlet (the
last 60° of a revolution) those stage values overshoot into a back flow that the true
solution never reaches, the error estimate explodes and the steps stay at ≈ 0.05° (README,
"Why Radau"). The method is L-stable and stiffly accurate (y₁ is the last stage).

The algorithm follows Hairer & Wanner, Solving ODEs II, §IV.8 (their code RADAU5):

- the Newton system (I − h A⊗J) ΔZ = … is transformed with the eigenvectors of A⁻¹ into one
  real system (γ/h − J) and one complex system ((α − iβ)/h − J) of the size of the
  dynamic states; both are factorised once per step size and Jacobian;
- the Jacobian (forward differences, as for the Rosenbrock methods) is kept for the next
  step when the Newton iteration contracted fast (rate ≤ JAC_KEEP_RATE), and the
  factorisations too when the step size is nearly unchanged;
- the error estimate is the embedded order-3 formula with the stiff filter
  (I − hγ₀J)⁻¹ (Hairer & Wanner, Eq. IV.8.20), improved once with f(y₀ + err) after a
  rejection;
- step sizes from the estimate and Gustafsson's predictive controller;
- dense output: the collocation polynomial (degree 3), written in the form the Rosenbrock
  dense output uses so that the output, knock and extreme helpers of ``integrator`` serve
  both; the Newton iteration starts from the previous step's polynomial, extrapolated.

The trailing states (time and the books) are pure integrals: they take no part in the
Newton iteration; their stage increments are the collocation quadrature of their
right-hand sides at the stage values.

All coefficients are computed here from the nodes c = ((4 − √6)/10, (4 + √6)/10, 1) and
checked in tests/test_radau.py against the order conditions.
"""

from __future__ import annotations

import numpy as np

from . import fluid
from ._jit import jit
from .integrator import (
    H_MIN,
    _accept,
    _begin,
    _clip_step,
    _jacobian,
    _lu_solve,
    _physical,
    _shifted_factor,
    _write_output,
)
from .kernel import rhs
from .layout import COUNT, EXTREME, N_AUX, N_DYN, N_DYN_RIGID, N_STATE, STATUS

# --- coefficients -------------------------------------------------------------------------
N_STAGES = 3


def _coefficients():
    """Nodes, matrix A, its real block-diagonal form, the error weights and the dense output."""
    s6 = np.sqrt(6.0)
    c = np.array([(4.0 - s6) / 10.0, (4.0 + s6) / 10.0, 1.0])
    # collocation: A_ij = ∫₀^{c_i} ℓ_j(s) ds, ℓ_j the Lagrange basis on the nodes
    vander = np.vander(c, 3, increasing=True)  # rows (1, c_i, c_i²)
    a = np.empty((3, 3))
    for j in range(3):
        coef = np.linalg.solve(vander, np.eye(3)[j])  # ℓ_j(s) = Σ_k coef_k s^k
        for i in range(3):
            a[i, j] = sum(coef[k] * c[i] ** (k + 1) / (k + 1) for k in range(3))
    a_inv = np.linalg.inv(a)
    lam, vec = np.linalg.eig(a_inv)
    i_real = int(np.argmin(np.abs(lam.imag)))
    i_cplx = int(np.argmax(lam.imag))
    t = np.column_stack([vec[:, i_real].real, vec[:, i_cplx].real, vec[:, i_cplx].imag])
    t_inv = np.linalg.inv(t)
    m = t_inv @ a_inv @ t  # [[γ, 0, 0], [0, α, β], [0, −β, α]]
    gamma, alpha, beta = m[0, 0], m[1, 1], m[1, 2]
    # embedded order-3 solution with weight γ₀ = 1/γ at node 0 (Hairer & Wanner, IV.8):
    # Σ b̂_i c_i^(k−1) + γ₀ δ_k1 = 1/k, k = 1, 2, 3
    g0 = 1.0 / gamma
    rhs_b = np.array([1.0 - g0, 0.5, 1.0 / 3.0])
    b_hat = np.linalg.solve(vander.T, rhs_b)
    # ŷ₁ − y₁ = h γ₀ f₀ + Σ e_i Z_i with h F = A⁻¹ Z
    e = a_inv.T @ (b_hat - a[2])
    # dense output u(t) = (1 − t) y₀ + t (y₁ + (1 − t)(p₀ + p₁ t)·Z): u(c_i) = y₀ + Z_i
    # gives, with u − y₀ − t Z₃ = t (1 − t) Σ_j (d0_j + d1_j t) Z_j, for each Z_j a line
    dense = np.zeros((2, 3))
    for j in range(3):
        target = np.array([float(i == j) - c[i] * float(j == 2) for i in range(2)])  # at c₁, c₂
        w = c[:2] * (1.0 - c[:2])
        # d0 + d1 c_i = target_i / w_i
        mat = np.column_stack([np.ones(2), c[:2]])
        d0, d1 = np.linalg.solve(mat, target / w)
        # _dense_state evaluates Σ_r t^r dense[r] (Horner from the highest r): poly = dense[0] + t dense[1]
        dense[0, j], dense[1, j] = d0, d1
    return c, a, t, t_inv, gamma, alpha, beta, e, dense


C, A, T_MAT, T_INV, GAMMA, ALPHA, BETA, E_ERR, DENSE = _coefficients()

# --- Newton iteration and step control (Hairer & Wanner II, §IV.8) -------------------------
#: The error estimate is of order 3 while the solution is of order 5: the step control runs at
#: RTOL_FACTOR · rtol^(2/3) (Hairer & Wanner's RADAU5 choice, 0.1), which gives the accuracy
#: the Rosenbrock methods give at rtol (README, "Why Radau").
RTOL_FACTOR = 0.1
#: Most Newton iterations per step.
NEWTON_MAX = 7
#: Newton stops when the estimated remaining error (η ‖ΔW‖) is below this fraction of the
#: error tolerance: min(NEWTON_TOL_MAX, √rtol) (Hairer's fnewt). The converged stages'
#: residual enters the error estimate multiplied by |e₁| ≈ 2.8, so it must be well below 1.
NEWTON_TOL_MAX = 0.03
#: A Newton iteration contracting at this rate or faster keeps the Jacobian for the next step.
JAC_KEEP_RATE = 1e-3
#: A new step within this ratio range of the old keeps the old step and its factorisations.
KEEP_H_LOW, KEEP_H_HIGH = 1.0, 1.2
#: Safety factor and the limits of the step ratio.
SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 8.0
#: Step ratio after a failed Newton iteration (or a stage out of the physical range).
NEWTON_FAIL_FACTOR = 0.5


def method_args():
    """The tuple :func:`integrate` takes: (c, A, T, T⁻¹, γ, α, β, e, dense)."""
    return (C, A, T_MAT, T_INV, GAMMA, ALPHA, BETA, E_ERR, DENSE)


@jit
def _factorise(jac, h, gamma, alpha, beta, nd, lu_r, piv_r, lu_c, piv_c):
    """Factorise (γ/h − J) (real) and ((α − iβ)/h − J) (complex) over the dynamic block."""
    _shifted_factor(jac, gamma / h, nd, lu_r, piv_r)
    _shifted_factor(jac, complex(alpha, -beta) / h, nd, lu_c, piv_c)


@jit
def _scaled_norm(v, scale, nd, rows):
    """RMS of v[r, i] / scale[i] over the rows and the nd dynamic states."""
    acc = 0.0
    for r in range(rows):
        for i in range(nd):
            q = v[r, i] / scale[i]
            acc += q * q
    return np.sqrt(acc / (rows * nd))


@jit
def _newton(theta, h, y, Z, F, scale, nd, P, tab, m, lu_r, piv_r, lu_c, piv_c, eta_old, tol, work, counts):
    """Solve the collocation equations for the stage increments Z (3, n) from the guess in Z.

    F (3, n) receives the right-hand sides at the last stage values. Returns (converged,
    iterations, contraction rate); a stage out of the physical range does not converge.
    """
    c, a, t_mat, t_inv, gamma, alpha, beta = m
    ytmp, f1, aux, st_s, st_d = work
    n = y.shape[0]
    W = np.empty((N_STAGES, nd))
    G = np.empty((N_STAGES, nd))
    dW = np.empty((N_STAGES, nd))
    bc = np.empty(nd, dtype=np.complex128)
    for r in range(N_STAGES):  # W = T⁻¹ Z over the dynamic states
        for i in range(nd):
            acc = 0.0
            for k in range(N_STAGES):
                acc += t_inv[r, k] * Z[k, i]
            W[r, i] = acc
    rate = 1.0
    eta = max(eta_old, 1e-16) ** 0.8
    norm_old = 0.0
    inv_h = 1.0 / h
    for it in range(NEWTON_MAX):
        for k in range(N_STAGES):
            for i in range(n):
                ytmp[i] = y[i] + Z[k, i]
            if not _physical(ytmp):
                return False, it + 1, rate
            rhs(theta + c[k] * h, ytmp, P, tab[0], tab[1], tab[2], f1, aux, st_s, st_d)
            F[k, :] = f1
        counts[COUNT.RHS] += N_STAGES
        for r in range(N_STAGES):  # G = T⁻¹ F
            for i in range(nd):
                acc = 0.0
                for k in range(N_STAGES):
                    acc += t_inv[r, k] * F[k, i]
                G[r, i] = acc
        for i in range(nd):
            dW[0, i] = G[0, i] - gamma * inv_h * W[0, i]
            dW[1, i] = G[1, i] - inv_h * (alpha * W[1, i] + beta * W[2, i])
            dW[2, i] = G[2, i] - inv_h * (-beta * W[1, i] + alpha * W[2, i])
        _lu_solve(lu_r, piv_r, dW[0], nd)
        for i in range(nd):
            bc[i] = complex(dW[1, i], dW[2, i])
        _lu_solve(lu_c, piv_c, bc, nd)
        for i in range(nd):
            dW[1, i] = bc[i].real
            dW[2, i] = bc[i].imag
        norm = _scaled_norm(dW, scale, nd, N_STAGES)
        if not np.isfinite(norm):
            return False, it + 1, rate
        if it > 0:
            rate = norm / norm_old if norm_old > 0.0 else 0.0
            if rate >= 0.99:
                return False, it + 1, rate
            eta = rate / (1.0 - rate)
            # the iterations left cannot reach the tolerance at this rate
            if rate ** (NEWTON_MAX - 1 - it) / (1.0 - rate) * norm > tol:
                if it < NEWTON_MAX - 1:
                    return False, it + 1, rate
        norm_old = norm
        for r in range(N_STAGES):
            for i in range(nd):
                W[r, i] += dW[r, i]
        for k in range(N_STAGES):  # Z = T W
            for i in range(nd):
                acc = 0.0
                for r in range(N_STAGES):
                    acc += t_mat[k, r] * W[r, i]
                Z[k, i] = acc
        if eta * norm <= tol:
            # the integrals: collocation quadrature of their right-hand sides
            for k in range(N_STAGES):
                for i in range(nd, n):
                    acc = 0.0
                    for j in range(N_STAGES):
                        acc += a[k, j] * F[j, i]
                    Z[k, i] = h * acc
            return True, it + 1, rate
    return False, NEWTON_MAX, rate


@jit
def _error_estimate(theta, h, y, f0, Z, scale_err, nd, P, tab, gamma, e, lu_r, piv_r, err_vec, improve, work, counts):
    """Scaled norm of (I − hγ₀J)⁻¹ (hγ₀ f₀ + Σ e_i Z_i), optionally improved with f(y₀ + err)."""
    ytmp, f1, aux, st_s, st_d = work
    n = y.shape[0]
    g0h = h / gamma  # h γ₀
    ez = np.empty(nd)
    for i in range(nd):
        acc = 0.0
        for k in range(N_STAGES):
            acc += e[k] * Z[k, i]
        ez[i] = acc / g0h
        err_vec[i] = f0[i] + ez[i]
    _lu_solve(lu_r, piv_r, err_vec, nd)  # (γ/h − J)⁻¹ (…)/(hγ₀) = (I − hγ₀J)⁻¹ (…)
    err = 0.0
    for i in range(nd):
        q = err_vec[i] / scale_err[i]
        err += q * q
    err = np.sqrt(err / nd)
    if improve and err >= 1.0:
        for i in range(n):
            ytmp[i] = y[i] + (err_vec[i] if i < nd else 0.0)
        if _physical(ytmp):
            rhs(theta, ytmp, P, tab[0], tab[1], tab[2], f1, aux, st_s, st_d)
            counts[COUNT.RHS] += 1
            for i in range(nd):
                err_vec[i] = f1[i] + ez[i]
            _lu_solve(lu_r, piv_r, err_vec, nd)
            err = 0.0
            for i in range(nd):
                q = err_vec[i] / scale_err[i]
                err += q * q
            err = np.sqrt(err / nd)
    return err


@jit
def _extrapolate_stages(Z, Zold, c, ratio, y, ynew_old, dense, n):
    """Newton start: the previous step's collocation polynomial at 1 + c_i·ratio, minus y (= its y₁)."""
    for k in range(N_STAGES):
        t = 1.0 + c[k] * ratio
        t1 = 1.0 - t
        for i in range(n):
            poly = 0.0
            for r in range(dense.shape[0] - 1, -1, -1):
                kr = 0.0
                for j in range(N_STAGES):
                    kr += dense[r, j] * Zold[j, i]
                poly = kr + t * poly
            # u(t) − y₁ with u(t) = (1 − t) y₀ + t (y₁ + (1 − t) poly), y₀ = y₁ − Z₃
            Z[k, i] = t1 * (-Zold[2, i]) + t * t1 * poly


@jit
def integrate(y0, theta_end, n_out, P, tab, rtol, floor, nd, h_init, method, breaks, stop,
              out_y, out_aux, events, counts, extremes, trace):  # fmt: skip
    """Integrate dy/dθ from θ = 0 to ``theta_end`` (rad) with Radau IIA; the arguments and the
    returned status are those of :func:`rvmodel.integrator.integrate` (``method`` is
    :func:`method_args`)."""
    c, a, t_mat, t_inv, gamma, alpha, beta, e, dense = method
    m = (c, a, t_mat, t_inv, gamma, alpha, beta)
    n = N_STATE
    y = y0.copy()
    ynew = np.empty(n)
    f0 = np.empty(n)
    fnew = np.empty(n)
    err_vec = np.empty(n)
    ydense = np.empty(n)
    Z = np.zeros((N_STAGES, n))
    Zold = np.zeros((N_STAGES, n))
    F = np.empty((N_STAGES, n))
    scale = np.empty(nd)
    scale_err = np.empty(nd)
    aux = np.empty(N_AUX)
    work = (np.empty(n), np.empty(n), np.empty(N_AUX), np.empty(fluid.NQ), np.empty(fluid.NQ))
    jac = np.empty((n, N_DYN + 1))
    lu_r = np.empty((N_DYN, N_DYN))
    piv_r = np.empty(N_DYN, dtype=np.int64)
    lu_c = np.empty((N_DYN, N_DYN), dtype=np.complex128)
    piv_c = np.empty(N_DYN, dtype=np.int64)
    contact_prev = np.zeros(2)
    counts[:] = 0
    knocks = nd > N_DYN_RIGID
    d_out = theta_end / n_out
    rtol = RTOL_FACTOR * rtol ** (2.0 / 3.0)  # the estimate is of order 3, the method of order 5
    newton_tol = min(NEWTON_TOL_MAX, np.sqrt(rtol))

    theta = 0.0
    i_break = _begin(y, f0, aux, P, tab, knocks, breaks, d_out, out_y, out_aux, counts, extremes, contact_prev, work)
    j_out = 1
    h = min(h_init, d_out)
    jac_fresh = False
    need_jac = True
    h_lu = -1.0
    eta = 1.0
    first = True
    rejected = False
    have_old = False  # Zold holds the last accepted step's polynomial (none after a corner)
    h_old = h
    h_acc = h
    err_acc = 1e-2
    while theta < theta_end:
        if stop[0] != 0:
            return STATUS.STOPPED
        h, t_next, hit = _clip_step(theta, h, breaks, i_break, theta_end, d_out)
        if need_jac:
            _jacobian(theta, y, f0, nd, floor, d_out, P, tab, jac, work)
            counts[COUNT.JACOBIANS] += 1
            counts[COUNT.RHS] += nd + 1
            jac_fresh = True
            need_jac = False
            h_lu = -1.0
        if h != h_lu:
            _factorise(jac, h, gamma, alpha, beta, nd, lu_r, piv_r, lu_c, piv_c)
            h_lu = h
        for i in range(nd):
            scale[i] = rtol * (abs(y[i]) + floor[i])
        if have_old:
            _extrapolate_stages(Z, Zold, c, h / h_old, y, y, dense, n)
        else:
            Z[:, :] = 0.0
        ok, iters, rate = _newton(theta, h, y, Z, F, scale, nd, P, tab, m, lu_r, piv_r, lu_c, piv_c, eta, newton_tol,
                                  work, counts)  # fmt: skip
        n_try = counts[COUNT.STEPS] + counts[COUNT.REJECTED]
        if not ok:
            if n_try < trace.shape[0]:
                trace[n_try, 0] = theta
                trace[n_try, 1] = h
                trace[n_try, 2] = np.inf
                trace[n_try, 3] = -1.0
            counts[COUNT.REJECTED] += 1
            h *= NEWTON_FAIL_FACTOR
            need_jac = not jac_fresh
            rejected = True
            have_old = False
            if h < H_MIN:
                return STATUS.STEP_UNDERFLOW
            continue
        eta = max(rate / (1.0 - rate), 1e-16) if iters > 1 else eta
        for i in range(n):
            ynew[i] = y[i] + Z[N_STAGES - 1, i]
        for i in range(nd):
            scale_err[i] = rtol * (max(abs(y[i]), abs(ynew[i])) + floor[i])
        err = _error_estimate(theta, h, y, f0, Z, scale_err, nd, P, tab, gamma, e, lu_r, piv_r, err_vec,
                              first or rejected, work, counts)  # fmt: skip
        if n_try < trace.shape[0]:
            trace[n_try, 0] = theta
            trace[n_try, 1] = h
            trace[n_try, 2] = err
            big = -1.0
            for i in range(nd):
                q = abs(err_vec[i]) / scale_err[i]
                if q > big:
                    big = q
                    trace[n_try, 3] = i
        fac = min(SAFETY, SAFETY * (2 * NEWTON_MAX + 1) / (2 * NEWTON_MAX + iters))
        quot = max(1.0 / MAX_FACTOR, min(1.0 / MIN_FACTOR, max(err, 1e-10) ** 0.25 / fac))
        h_prop = h / quot
        if err > 1.0 or not _physical(ynew):
            counts[COUNT.REJECTED] += 1
            h = h_prop if not first else 0.1 * h
            rejected = True
            have_old = False
            if not jac_fresh:
                need_jac = True
            if h < H_MIN:
                return STATUS.STEP_UNDERFLOW
            continue
        # accepted
        if not first:  # Gustafsson's predictive controller
            facgus = (h_acc / h) * (max(err, 1e-10) ** 2 / err_acc) ** 0.25 / fac
            facgus = max(1.0 / MAX_FACTOR, min(1.0 / MIN_FACTOR, facgus))
            quot = max(quot, facgus)
            h_prop = h / quot
        h_acc = h
        err_acc = max(err, 1e-2)
        i_before = i_break
        theta, j_out, i_break = _accept(theta, h, t_next if hit else theta + h, y, ynew, f0, fnew, Z, dense, aux, P,
                                        tab, knocks, j_out, n_out, d_out, breaks, i_break, out_y, out_aux, extremes,
                                        counts, events, contact_prev, ydense, err_vec, work)  # fmt: skip
        corner = i_break != i_before
        Zold[:, :] = Z
        h_old = h
        have_old = not corner
        if rejected:
            h_prop = min(h_prop, h)
        jac_fresh = False
        need_jac = not (iters == 1 or rate <= JAC_KEEP_RATE)
        if not need_jac and KEEP_H_LOW <= h_prop / h <= KEEP_H_HIGH:
            h_prop = h  # keep the step and the factorisations
        h = h_prop
        first = False
        rejected = False
        extremes[EXTREME.H_LAST] = h
    while j_out <= n_out:
        _write_output(j_out, y, aux, out_y, out_aux)
        j_out += 1
    return STATUS.OK
