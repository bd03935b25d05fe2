"""A compiled variable-order BDF integrator (orders 1-5, Nordsieck form) for one revolution.

The method of LSODE's stiff option (Hindmarsh 1983, "ODEPACK"; Byrne & Hindmarsh 1975),
written here from its published description: the history is the Nordsieck array
z_j = h^j y^(j)/j! (j = 0..q); a step predicts z with the Pascal matrix, corrects with a
modified Newton iteration on

    h f(θ + h, z₀ + l₀ e) = z₁ + e,      (I − h l₀ J) δ = h f − z₁ − e,

and updates z ← z + l e, where l (l₁ = 1) are the fixed-step BDF coefficients of order q
(the coefficients of Π_{i=1..q} (1 + x/i)). The local error estimate is l₀ ‖e‖/(q + 1);
step size and order change after q + 1 steps at one (h, q), to whichever of q − 1, q,
q + 1 allows the longest step (LSODE's safety factors 1.3, 1.2, 1.4); the Jacobian is kept
over steps and taken afresh every JAC_AGE_MAX steps or when the iteration does not
converge.

Why here: a BDF method has stage order = order, so it keeps its order on the stiff chamber
equations, where a Rosenbrock method drops to about order 2-3 (measured: Rodas4's local
error there grows as h³, rosenbrock.py); and a step costs one to six Newton right-hand sides
plus one free one at its end, with a Jacobian every few steps (nd right-hand sides: the
Newton iteration needs no ∂f/∂θ, which a Rosenbrock step does), instead of Rodas4's 12. A
default revolution: 656 steps, 184 Jacobians (most after an iteration that did not converge
on an older one), 4 596 right-hand sides against Rodas4's 9 232 (docs/benchmark.md).
The default integrator (solver.DEFAULT_METHOD).

Why many of its Newton iterations fail at an open port, and what was tried against that
(damping, Jacobian ages, lower highest orders, LSODE's other rules): docs/numerics.md, NR-7.

As in rosenbrock.integrate: the Newton iteration runs over the ``nd`` leading states; the
trailing ones (time and the books) are integrals, corrected explicitly; every step holds the
flows' directions of its start (rosenbrock, "Flow reversals"); a step ends at each corner of
the port schedules (``breaks``), and the history goes on across it (restarting at order 1
there was measured: no fewer steps); the output rows come from the Nordsieck polynomial,
their outputs from one free right-hand side there.
"""

from __future__ import annotations

import numpy as np

from .._jit import inline_jit, jit
from .kernel import FREE, contact_state, rhs
from .layout import AUX, COUNT, EXTREME, N_AUX, N_DYN_RIGID, N_STATE, STATUS
from .rosenbrock import (
    H_MIN,
    N_INSIDE,
    _begin,
    _clip_step,
    _dense_row,
    _finish_step,
    _hold_directions,
    _iteration_matrix,
    _jacobian,
    _lu_solve,
    _physical,
    _sample_point,
    _workspace,
    _write_output,
)

#: The error test's tolerance is this times ``rtol``: BDF's local error estimate at a given
#: rtol leaves a larger global error here than Rodas4's (measured against LSODA at 1e-8, at
#: the tests' cases: indicated work 2e-5-1.1e-4 at factor 1, see tests/test_reference.py).
RTOL_FACTOR = 0.3
#: Highest order.
MAX_ORDER = 5
#: Newton iterations a step may take before it counts as not converging.
MAX_NEWTON = 6
#: Steps a Jacobian is kept for.
JAC_AGE_MAX = 8
# Step ratios (new step / old step, dimensionless):
#: after an iteration that did not converge with a fresh Jacobian;
NEWTON_FAIL_FACTOR = 0.25
#: the largest at an order/step change;
MAX_GROWTH = 10.0
#: the largest and the smallest after a failed error test.
MAX_AFTER_REJECT = 0.9
MIN_FACTOR = 0.2
#: Error test failures in a row after which the method restarts at order 1.
RESTART_AFTER = 3
#: Safety factors of the step ratios for order q − 1, q, q + 1 (LSODE's).
SAFETY_DOWN, SAFETY_SAME, SAFETY_UP = 1.3, 1.2, 1.4
#: A step ratio below this at an order/step decision keeps h (not worth a new matrix).
MIN_CHANGE = 1.1
#: A step in contact is sampled inside (rosenbrock.N_INSIDE right-hand sides, for the force
#: and torque extremes) only where the penetration δ at its middle is off the chord of δ at
#: its ends by more than this fraction of δ (dimensionless): only there can a force peak
#: lie between the ends by about as much; elsewhere the step ends resolve the force. BDF's
#: steps in contact are short (mean 0.005° at 20 µm, 120 rpm, 2 bar(g), against a ringing
#: period of ~0.7°), and sampling all 1 760 of them a revolution cost 5 280 of its 17 350
#: right-hand sides. Measured there (before the solver's rigid-vane warm-up): 13 640
#: right-hand sides a revolution, the largest contact force unchanged (14.552 N; 14.510 N
#: with no samples inside; 14.548 N at rtol 1e-7).
PEAK_BULGE = 1e-3


def _coefficients():
    """l (MAX_ORDER + 1, MAX_ORDER + 2): row q holds l₀..l_q of order q (l₁ = 1)."""
    el = np.zeros((MAX_ORDER + 1, MAX_ORDER + 2))
    poly = np.array([1.0])  # coefficients of Π (x + i), lowest power first
    for q in range(1, MAX_ORDER + 1):
        poly = np.convolve(poly, [float(q), 1.0])
        el[q, : q + 1] = poly / poly[1]
    return el


EL = _coefficients()


@inline_jit
def _copy_rows(src, dst, rows, n):
    """dst[:rows, :n] = src[:rows, :n] (a loop: see rosenbrock._workspace)."""
    for j in range(rows):
        for i in range(n):
            dst[j, i] = src[j, i]


@inline_jit
def _norm(v, y, rtol, floor, nd):
    """RMS of v over the dynamic states, each on rtol·(|y| + floor)."""
    acc = 0.0
    for i in range(nd):
        r = v[i] / (rtol * (abs(y[i]) + floor[i]))
        acc += r * r
    return np.sqrt(acc / nd)


@inline_jit
def _predict(z, q, n):
    """z ← z·A (Pascal): the Nordsieck array advanced by one step of the polynomial."""
    for k in range(q):
        for j in range(q, k, -1):
            for i in range(n):
                z[j - 1, i] += z[j, i]


@inline_jit
def _rescale(z, q, ratio, n):
    """The history for a step ``ratio`` times as long: z_j ← ratio^j z_j."""
    r = 1.0
    for j in range(1, q + 1):
        r *= ratio
        for i in range(n):
            z[j, i] *= r


@inline_jit
def _nordsieck_state(s, z, q, out):
    """y at the fraction s ∈ [−1, 0] of the step back from its end: Σ_j z_j s^j."""
    n = out.shape[0]
    for i in range(n):
        acc = z[q, i]
        for j in range(q - 1, -1, -1):
            acc = z[j, i] + s * acc
        out[i] = acc


@inline_jit
def _correct(theta1, h, q, z, e, y, f, nd, P, tab, lock, jac, lu, piv, rtol, floor, counts, work):
    """The Newton iteration of one step; returns (converged, its last update's norm).

    On return ``y`` = z₀ + l₀ e is the corrected state, ``f`` the right-hand side at the
    iterate before the last correction. The integrals take the same linearised update as the dynamic states
    (δ_k = r_k + h l₀ Σ_j J_kj δ_j), so that linear invariants such as the mass books hold to
    round-off whether or not the iteration has fully converged.
    """
    ytmp, f1, aux, st_s, st_d, _ = work
    n = y.shape[0]
    l0 = EL[q, 0]
    hl0 = h * l0
    for i in range(n):
        e[i] = 0.0
        y[i] = z[0, i]
    crate = 0.7
    del_prev = 0.0
    conit = 0.5 / (q + 2)
    tesco = (q + 1) / l0
    for m in range(MAX_NEWTON):
        if not _physical(y):
            return False, np.inf
        rhs(theta1, y, P, tab[0], tab[1], tab[2], f, aux, st_s, st_d, lock)
        counts[COUNT.RHS] += 1
        for i in range(nd):
            f1[i] = (h * f[i] - z[1, i] - e[i]) / hl0  # (I/(h l0) − J) δ = r/(h l0)
        _lu_solve(lu, piv, f1, nd)
        for i in range(nd):
            e[i] += f1[i]
            y[i] = z[0, i] + l0 * e[i]
        for i in range(nd, n):  # integrals: no coupling back, δ = r + h l₀ J δ_dyn
            acc = h * f[i] - z[1, i] - e[i]
            for j in range(nd):
                acc += hl0 * jac[i, j] * f1[j]
            e[i] += acc
            y[i] = z[0, i] + l0 * e[i]
        dlt = _norm(f1, y, rtol, floor, nd)
        if m > 0:
            crate = max(0.2 * crate, dlt / del_prev)
        dcon = dlt * min(1.0, 1.5 * crate) / (tesco * conit)
        if dcon <= 1.0:
            return _physical(y), dlt
        if m > 0 and dlt > 2.0 * del_prev:
            return False, dlt
        del_prev = dlt
    return False, np.inf


@inline_jit
def _accept_rows(j_out, n_out, d_out, theta_new, h, z, q, aux_end, ynew, P, tab, out_y, out_aux, extremes, counts,
                 ydense, dy, work):  # fmt: skip
    """Output rows in (θ_new − h, θ_new] from the Nordsieck polynomial; returns the next row."""
    while j_out <= n_out and j_out * d_out <= theta_new + 1e-12 * d_out:
        t_out = j_out * d_out
        if abs(t_out - theta_new) <= 1e-12 * d_out:
            _write_output(j_out, ynew, aux_end, out_y, out_aux)
        else:
            _nordsieck_state((t_out - theta_new) / h, z, q, ydense)
            _dense_row(j_out, t_out, ydense, P, tab, out_y, out_aux, extremes, counts, dy, work)
        j_out += 1
    return j_out


@inline_jit
def _sample_inside(theta_new, h, z, q, P, tab, extremes, ydense, dy, work):
    """Largest |contact force| and the torque extremes at N_INSIDE points inside the step."""
    for k in range(1, N_INSIDE + 1):
        s = k / (N_INSIDE + 1.0) - 1.0
        _nordsieck_state(s, z, q, ydense)
        _sample_point(theta_new + s * h, ydense, P, tab, extremes, dy, work)


@inline_jit
def _peak_inside(theta_new, h, z, q, P, d_start, ydense):
    """Whether the contact force may peak between a step's ends: the penetration δ (m) at the
    step's middle (from the step's polynomial z, no right-hand side) is off the chord of δ
    at its ends (d_start at θ_new − h, rad) by more than PEAK_BULGE of the largest of the
    three."""
    d_end, _ = contact_state(theta_new, z[0], P)
    _nordsieck_state(-0.5, z, q, ydense)
    d_mid, _ = contact_state(theta_new - 0.5 * h, ydense, P)
    scale = max(abs(d_start), abs(d_end), abs(d_mid))
    return abs(d_mid - 0.5 * (d_start + d_end)) > PEAK_BULGE * scale


@inline_jit
def _order_change(q, dsm, e, e_prev, z, y, rtol, floor, nd, may_rise):
    """Step ratios for orders q − 1, q and (if ``may_rise``) q + 1 from this step's error
    (LSODE's estimates); returns (ratio, new order)."""
    r_same = 1.0 / (SAFETY_SAME * dsm ** (1.0 / (q + 1)) + 1.2e-6)
    r_down = 0.0
    if q > 1:
        fact = 1.0
        for k in range(2, q):
            fact *= k
        ddn = _norm(z[q], y, rtol, floor, nd) * fact  # error of order q − 1: h^q y^(q)/q = (q − 1)! z_q
        r_down = 1.0 / (SAFETY_DOWN * ddn ** (1.0 / q) + 1.3e-6)
    r_up = 0.0
    if may_rise and q < MAX_ORDER:
        l0 = EL[q, 0]
        acc = 0.0
        for i in range(nd):
            d = (e[i] - e_prev[i]) / (rtol * (abs(y[i]) + floor[i]))
            acc += d * d
        dup = np.sqrt(acc / nd) * l0 / (q + 2)
        r_up = 1.0 / (SAFETY_UP * dup ** (1.0 / (q + 2)) + 1.4e-6)
    if r_same >= r_up and r_same >= r_down:
        return r_same, q
    if r_up >= r_down:
        return r_up, q + 1
    return r_down, q - 1


@inline_jit
def _trace_row(trace, n_try, theta, h, err):
    """Record an attempted step (error inf: the iteration did not converge; no worst state)."""
    if n_try < trace.shape[0]:
        trace[n_try, 0] = theta
        trace[n_try, 1] = h
        trace[n_try, 2] = err
        trace[n_try, 3] = -1.0


@jit
def integrate_bdf(y0, theta_end, n_out, P, tab, rtol, floor, nd, h_init, method, breaks, hold, stop,
                  out_y, out_aux, events, counts, extremes, trace):  # fmt: skip
    """As rosenbrock.integrate (same arguments and outputs; ``method`` is ignored), by BDF.

    In ``trace`` an error of inf marks a step whose Newton iteration did not converge (or
    left the physical range); the worst-state column is -1 throughout.
    """
    rtol = rtol * RTOL_FACTOR
    n = N_STATE
    z = np.zeros((MAX_ORDER + 2, n))
    z_saved = np.zeros((MAX_ORDER + 2, n))
    e = np.zeros(n)
    e_prev = np.zeros(n)
    y = y0.copy()
    ynew = np.empty(n)
    f0 = np.empty(n)
    fnew = np.empty(n)
    fit = np.empty(n)
    ydense = np.empty(n)
    dy = np.empty(n)
    aux = np.empty(N_AUX)
    lock = FREE.copy()
    work, jac, lu, piv = _workspace(n)
    contact_prev = np.zeros(2)
    knocks = nd > N_DYN_RIGID
    d_out = theta_end / n_out

    theta = 0.0
    i_break = _begin(y, f0, aux, P, tab, knocks, breaks, d_out, out_y, out_aux, counts, extremes, contact_prev, work,
                     hold, lock)  # fmt: skip
    j_out = 1
    h = min(h_init, d_out)
    q = 1
    restart = True
    jac_age = JAC_AGE_MAX
    jac_fresh = False
    hl_lu = -1.0
    steps_at = 0  # steps taken at this (h, q)
    fails = 0
    while theta < theta_end:
        if stop[0] != 0:
            return STATUS.STOPPED
        if restart:  # order 1 from the current state: z₀ = y, z₁ = h f
            q = 1
            for i in range(n):
                z[0, i] = y[i]
                z[1, i] = h * f0[i]
            steps_at = 0
            restart = False
        h_clip, t_next, hit = _clip_step(theta, h, breaks, i_break, theta_end, d_out)
        if h_clip != h:
            _rescale(z, q, h_clip / h, n)
            h = h_clip
            steps_at = 0
        if jac_age >= JAC_AGE_MAX:
            counts[COUNT.RHS] += _jacobian(theta, y, f0, nd, floor, d_out, P, tab, lock, jac, work, False)
            counts[COUNT.JACOBIANS] += 1
            jac_age = 0
            jac_fresh = True
            hl_lu = -1.0
        if h * EL[q, 0] != hl_lu:
            _iteration_matrix(jac, h, EL[q, 0], nd, lu, piv)
            hl_lu = h * EL[q, 0]
        _copy_rows(z, z_saved, q + 1, n)
        _predict(z, q, n)
        theta1 = t_next if hit else theta + h
        ok, _ = _correct(theta1, h, q, z, e, ynew, fit, nd, P, tab, lock, jac, lu, piv, rtol, floor, counts, work)
        n_try = counts[COUNT.STEPS] + counts[COUNT.REJECTED]
        if not ok:
            _copy_rows(z_saved, z, q + 1, n)
            counts[COUNT.REJECTED] += 1
            _trace_row(trace, n_try, theta, h, np.inf)
            if not jac_fresh:
                jac_age = JAC_AGE_MAX  # first a fresh Jacobian at the same step
            else:
                _rescale(z, q, NEWTON_FAIL_FACTOR, n)
                h *= NEWTON_FAIL_FACTOR
                steps_at = 0
            if h < H_MIN:  # did not converge down to the smallest step
                return STATUS.STEP_UNDERFLOW if _physical(ynew) else STATUS.RANGE
            continue
        dsm = _norm(e, ynew, rtol, floor, nd) * EL[q, 0] / (q + 1)
        _trace_row(trace, n_try, theta, h, dsm)
        if dsm > 1.0:  # error test failed: back to z, a shorter step (and maybe a lower order)
            _copy_rows(z_saved, z, q + 1, n)
            counts[COUNT.REJECTED] += 1
            fails += 1
            if fails >= RESTART_AFTER:
                h *= 0.1
                restart = True
                fails = 0
            else:
                ratio, q = _order_change(q, dsm, e, e, z, y, rtol, floor, nd, False)
                ratio = min(MAX_AFTER_REJECT, max(MIN_FACTOR, ratio))
                _rescale(z, q, ratio, n)
                h *= ratio
            steps_at = 0
            if h < H_MIN:
                return STATUS.STEP_UNDERFLOW
            continue
        # accepted: z ← z + l e
        fails = 0
        for j in range(q + 1):
            lj = EL[q, j]
            for i in range(n):
                z[j, i] += lj * e[i]
        theta_new = theta1
        rhs(theta_new, ynew, P, tab[0], tab[1], tab[2], fnew, aux, work[3], work[4], work[5])
        counts[COUNT.RHS] += 1
        j_out = _accept_rows(j_out, n_out, d_out, theta_new, h, z, q, aux, ynew, P, tab, out_y, out_aux, extremes,
                             counts, ydense, dy, work)  # fmt: skip
        if (
            knocks
            and (contact_prev[0] > 0.0 or aux[AUX.FC] != 0.0)
            and _peak_inside(theta_new, h, z, q, P, contact_prev[0], ydense)
        ):
            _sample_inside(theta_new, h, z, q, P, tab, extremes, ydense, dy, work)
            counts[COUNT.RHS] += N_INSIDE
        i_break = _finish_step(theta_new, y, ynew, f0, fnew, aux, P, knocks, breaks, i_break, d_out, extremes, counts,
                               events, contact_prev)  # fmt: skip
        theta = theta_new
        jac_age += 1
        jac_fresh = False
        if hold:
            _hold_directions(aux, P, lock)
        steps_at += 1
        if steps_at > q:  # time to consider a new step and order
            ratio, q_new = _order_change(q, dsm, e, e_prev, z, y, rtol, floor, nd, True)
            if ratio >= MIN_CHANGE:
                ratio = min(ratio, MAX_GROWTH)
                if q_new > q:  # the new column from this step's correction: z_{q+1} ≈ l_q e/(q + 1)
                    lq = EL[q, q] / (q + 1)
                    for i in range(n):
                        z[q + 1, i] = lq * e[i]
                q = q_new
                _rescale(z, q, ratio, n)
                h *= ratio
            steps_at = 0
        for i in range(n):
            e_prev[i] = e[i]
        extremes[EXTREME.H_LAST] = h
    while j_out <= n_out:  # round-off at the end: the last row is the end state
        _write_output(j_out, y, aux, out_y, out_aux)
        j_out += 1
    return STATUS.OK
