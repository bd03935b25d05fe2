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

from .._jit import borrowed, inline_jit, jit
from .expander import EXPANDER
from .layout import COUNT, EXTREME, STATUS, slots
from .problem import build, make_workspace, named_outputs, named_settings, record
from .rosenbrock import (
    H_MIN,
    N_INSIDE,
    _begin,
    _clip_step,
    _dense_row,
    _end_rows,
    _finish_step,
    _iteration_matrix,
    _jacobian,
    _lu_solve,
    _sample_point,
    _trace_row,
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


@jit
def _nordsieck_state(s, z, q, out):
    """y at the fraction s ∈ [−1, 0] of the step back from its end: Σ_j z_j s^j."""
    n = out.shape[0]
    for i in range(n):
        acc = z[q, i]
        for j in range(q - 1, -1, -1):
            acc = z[j, i] + s * acc
        out[i] = acc


@inline_jit
def _correct(pb, theta1, h, q, z, e, y, f, f1, aux, lock, jac, lu, piv, a1, a2, a3, a4, w1, w2, floor, nd, rtol,
             counts):  # fmt: skip
    """The Newton iteration of one step from the predicted Nordsieck array ``z``; returns
    (converged, its last update's norm).

    On return ``y`` = z₀ + l₀ e is the corrected state (ws.ynew), ``e`` (bw.e) the correction,
    ``f`` (bw.fit) the right-hand side at the iterate before the last correction; ``f1`` and
    ``aux`` are work arrays, ``lock`` the held directions, ``jac`` the Jacobian and ``lu``,
    ``piv`` the iteration matrix's factors; a1..a4, w1, w2 the right-hand side's slots and
    work arrays (problem.py). The integrals take the same linearised update as the dynamic
    states (δ_k = r_k + h l₀ Σ_j J_kj δ_j), so that linear invariants such as the mass books
    hold to round-off whether or not the iteration has fully converged.
    """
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
        if not pb.physical(y):
            return False, np.inf
        pb.rhs(theta1, y, a1, a2, a3, a4, f, aux, w1, w2, lock)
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
            return pb.physical(y), dlt
        if m > 0 and dlt > 2.0 * del_prev:
            return False, dlt
        del_prev = dlt
    return False, np.inf


@inline_jit
def _accept_rows(pb, j_out, theta_new, h, z, q, ws, st, args, out):
    """Output rows in (θ_new − h, θ_new] from the Nordsieck polynomial; returns the next row."""
    d_out = st.d_out
    while j_out <= st.n_out and j_out * d_out <= theta_new + 1e-12 * d_out:
        t_out = j_out * d_out
        if abs(t_out - theta_new) <= 1e-12 * d_out:
            _write_output(j_out, ws.ynew, ws.aux, out)
        else:
            _nordsieck_state((t_out - theta_new) / h, z, q, ws.ydense)
            _dense_row(pb, j_out, t_out, ws, args, out)
        j_out += 1
    return j_out


@inline_jit
def _sample_inside(pb, theta_new, h, z, q, ws, args, out):
    """What the problem observes inside a step at N_INSIDE points of its polynomial."""
    for k in range(1, N_INSIDE + 1):
        s = k / (N_INSIDE + 1.0) - 1.0
        _nordsieck_state(s, z, q, ws.ydense)
        _sample_point(pb, theta_new + s * h, ws, args, out)


@inline_jit
def _peak_inside(pb, theta_new, h, z, q, args, d_start, ydense):
    """Whether the contact force may peak between a step's ends: the problem's contact depth
    (the expander: the penetration δ, m) at the step's middle (from the step's polynomial z,
    no right-hand side) is off the chord of δ at its ends (d_start at θ_new − h) by more than
    PEAK_BULGE of the largest of the three."""
    d_end = pb.contact_depth(theta_new, z[0], args)
    _nordsieck_state(-0.5, z, q, ydense)
    d_mid = pb.contact_depth(theta_new - 0.5 * h, ydense, args)
    scale = max(abs(d_start), abs(d_end), abs(d_mid))
    return abs(d_mid - 0.5 * (d_start + d_end)) > PEAK_BULGE * scale


@jit
def _order_change(q, dsm, e, e_prev, z, y, rtol, floor, nd, may_rise, max_order):
    """Step ratios for orders q − 1, q and (if ``may_rise`` and q < ``max_order``) q + 1 from
    this step's error (LSODE's estimates); returns (ratio, new order)."""
    r_same = 1.0 / (SAFETY_SAME * dsm ** (1.0 / (q + 1)) + 1.2e-6)
    r_down = 0.0
    if q > 1:
        fact = 1.0
        for k in range(2, q):
            fact *= k
        ddn = _norm(z[q], y, rtol, floor, nd) * fact  # error of order q − 1: h^q y^(q)/q = (q − 1)! z_q
        r_down = 1.0 / (SAFETY_DOWN * ddn ** (1.0 / q) + 1.3e-6)
    r_up = 0.0
    if may_rise and q < max_order:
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


# --- the loop's pieces: attempt, error test, accept, order and step change ------------------
#: The loop's integer and float scalars between its pieces (named slots of two arrays):
#: order q, steps at this (h, q), error test failures in a row, the Jacobian's age (steps),
#: whether it is fresh, whether to restart at order 1, the next corner, the next output row;
#: the angle θ (rad) at the step's start, the step h (rad), h l₀ of the iteration matrix,
#: the attempted step's end θ₁ (rad), its error norm.
IC = slots("IC", ["Q", "STEPS_AT", "FAILS", "JAC_AGE", "JAC_FRESH", "RESTART", "I_BREAK", "J_OUT"])
FC = slots("FC", ["THETA", "H", "HL_LU", "THETA1", "DSM"])

#: The BDF loop's own arrays: the Nordsieck array z (MAX_ORDER + 2, n) and its copy before a
#: step, the step's correction e and the last accepted one's, the right-hand side of the
#: Newton iteration.
BdfWork, BdfWorkType = record("BdfWork", "z z_saved e e_prev fit", __name__)


@inline_jit
def _start(pb, y0, st, args, out):
    """The workspaces, the first row and the scalars of the first step."""
    ws = make_workspace(pb, y0, st.nd, args)
    n = y0.shape[0]
    bw = BdfWork(np.zeros((MAX_ORDER + 2, n)), np.zeros((MAX_ORDER + 2, n)), np.zeros(n), np.zeros(n), np.empty(n))
    ic = np.zeros(IC.N, dtype=np.int64)
    fc = np.zeros(FC.N)
    ic[IC.I_BREAK] = _begin(pb, ws, st, args, out)
    ic[IC.J_OUT] = 1
    fc[FC.H] = min(st.h_init, st.d_out)
    ic[IC.Q] = 1
    ic[IC.RESTART] = 1
    ic[IC.JAC_AGE] = JAC_AGE_MAX
    fc[FC.HL_LU] = -1.0
    return ws, bw, ic, fc


@inline_jit
def _attempt(pb, z, z_saved, e, fit, y, f0, ynew, ytmp, f1, aux, lock, jac, lu, piv, a1, a2, a3, a4, w1, w2, floor,
             breaks, counts, st, ic, fc, rtol):  # fmt: skip
    """One attempted step from θ: a restart at order 1 if due, the step clipped at the next
    corner, a fresh Jacobian if due, the iteration matrix, the prediction and the Newton
    correction. Returns whether the iteration converged (fc[THETA1]: the step's end).

    The arrays of the records (bw: z, z_saved, e, fit; ws: y, f0, ynew, ytmp, f1, aux (ws.aux_tmp),
    lock, jac, lu, piv, the right-hand side's slots a1..a4 and work arrays w1, w2; st: floor,
    breaks; out: counts) come unpacked (the driver's note); ``st`` for its scalars."""
    n = y.shape[0]
    nd = st.nd
    theta, h = fc[FC.THETA], fc[FC.H]
    if ic[IC.RESTART]:  # order 1 from the current state: z₀ = y, z₁ = h f
        ic[IC.Q] = 1
        for i in range(n):
            z[0, i] = y[i]
            z[1, i] = h * f0[i]
        ic[IC.STEPS_AT] = 0
        ic[IC.RESTART] = 0
    q = ic[IC.Q]
    h_clip, t_next, hit = _clip_step(theta, h, breaks, st.theta_end, st.d_out, ic[IC.I_BREAK])
    if h_clip != h:
        _rescale(z, q, h_clip / h, n)
        h = h_clip
        ic[IC.STEPS_AT] = 0
    if ic[IC.JAC_AGE] >= JAC_AGE_MAX:
        counts[COUNT.RHS] += _jacobian(pb, theta, y, f0, ytmp, f1, jac, aux, lock, a1, a2, a3, a4, w1, w2, floor, nd,
                                       st.d_out, False)  # fmt: skip
        counts[COUNT.JACOBIANS] += 1
        ic[IC.JAC_AGE] = 0
        ic[IC.JAC_FRESH] = 1
        fc[FC.HL_LU] = -1.0
    if h * EL[q, 0] != fc[FC.HL_LU]:
        _iteration_matrix(jac, h, EL[q, 0], nd, lu, piv)
        fc[FC.HL_LU] = h * EL[q, 0]
    _copy_rows(z, z_saved, q + 1, n)
    _predict(z, q, n)
    fc[FC.H] = h
    fc[FC.THETA1] = t_next if hit else theta + h
    ok, _ = _correct(pb, fc[FC.THETA1], h, q, z, e, ynew, fit, f1, aux, lock, jac, lu, piv, a1, a2, a3, a4, w1, w2,
                     floor, nd, rtol, counts)  # fmt: skip
    return ok


@inline_jit
def _newton_failed(pb, z, z_saved, ynew, counts, trace, ic, fc):
    """After an iteration that did not converge: back to z, first a fresh Jacobian at the same
    step, then a shorter step. Returns STATUS.OK to go on, else why the run ends."""
    _trace_row(counts, trace, fc[FC.THETA], fc[FC.H], np.inf, -1.0)
    q, n = ic[IC.Q], ynew.shape[0]
    _copy_rows(z_saved, z, q + 1, n)
    counts[COUNT.REJECTED] += 1
    if not ic[IC.JAC_FRESH]:
        ic[IC.JAC_AGE] = JAC_AGE_MAX
    else:
        _rescale(z, q, NEWTON_FAIL_FACTOR, n)
        fc[FC.H] *= NEWTON_FAIL_FACTOR
        ic[IC.STEPS_AT] = 0
    if fc[FC.H] < H_MIN:  # did not converge down to the smallest step
        return STATUS.STEP_UNDERFLOW if pb.physical(ynew) else STATUS.RANGE
    return STATUS.OK


@inline_jit
def _error_test(z, z_saved, e, y, ynew, floor, nd, counts, trace, ic, fc, rtol):
    """The local error estimate l₀ ‖e‖/(q + 1) of a converged step (fc[DSM]); whether it passes.
    A step that fails goes back to z with a shorter step and maybe a lower order, or after
    RESTART_AFTER failures in a row restarts at order 1 with a tenth of the step."""
    q = ic[IC.Q]
    dsm = _norm(e, ynew, rtol, floor, nd) * EL[q, 0] / (q + 1)
    fc[FC.DSM] = dsm
    _trace_row(counts, trace, fc[FC.THETA], fc[FC.H], dsm, -1.0)
    if dsm <= 1.0:
        return True
    n = y.shape[0]
    _copy_rows(z_saved, z, q + 1, n)
    counts[COUNT.REJECTED] += 1
    ic[IC.FAILS] += 1
    if ic[IC.FAILS] >= RESTART_AFTER:
        fc[FC.H] *= 0.1
        ic[IC.RESTART] = 1
        ic[IC.FAILS] = 0
    else:
        ratio, q = _order_change(q, dsm, e, e, z, y, rtol, floor, nd, False, 0)
        ratio = min(MAX_AFTER_REJECT, max(MIN_FACTOR, ratio))
        _rescale(z, q, ratio, n)
        fc[FC.H] *= ratio
        ic[IC.Q] = q
    ic[IC.STEPS_AT] = 0
    return False


@inline_jit
def _accept_step(pb, z, e, y, f0, ynew, fnew, aux, lock, free, contact, a1, a2, a3, a4, w1, w2, breaks, counts,
                 extremes, events, args, ws, st, out, ic, fc):  # fmt: skip
    """A step that passed: z ← z + l e, the end's right-hand side, the output rows, the samples
    inside (if the problem is in contact and its depth bulges), the step's end recorded.

    The arrays of every step come unpacked (the driver's note: bw z, e; ws y, f0, ynew, fnew,
    aux, lock, free, contact, the right-hand side's slots and work arrays; st breaks; out
    counts, extremes, events); the records for the output rows and the samples inside."""
    q, n = ic[IC.Q], y.shape[0]
    h = fc[FC.H]
    ic[IC.FAILS] = 0
    for j in range(q + 1):
        lj = EL[q, j]
        for i in range(n):
            z[j, i] += lj * e[i]
    theta_new = fc[FC.THETA1]
    pb.rhs(theta_new, ynew, a1, a2, a3, a4, fnew, aux, w1, w2, free)  # the end's, free (as _end_rhs)
    counts[COUNT.RHS] += 1
    ic[IC.J_OUT] = _accept_rows(pb, ic[IC.J_OUT], theta_new, h, z, q, ws, st, args, out)
    if pb.in_contact(aux, args, contact) and _peak_inside(pb, theta_new, h, z, q, args, contact[0], ws.ydense):
        _sample_inside(pb, theta_new, h, z, q, ws, args, out)
        counts[COUNT.RHS] += N_INSIDE
    ic[IC.I_BREAK] = _finish_step(pb, theta_new, y, f0, ynew, fnew, aux, contact, breaks, st.d_out, args, counts,
                                  extremes, events, ic[IC.I_BREAK])  # fmt: skip
    fc[FC.THETA] = theta_new
    ic[IC.JAC_AGE] += 1
    ic[IC.JAC_FRESH] = 0
    if st.hold:
        pb.hold(aux, args, lock)
    ic[IC.STEPS_AT] += 1


@inline_jit
def _order_and_step(z, e, bw, y, floor, nd, max_order, extremes, ic, fc, rtol):
    """After q + 1 steps at one (h, q): the order among q − 1, q, q + 1 (at most ``max_order``)
    that allows the longest step, and that step (unless the gain is below MIN_CHANGE).

    ``bw`` (the BdfWork record, for its e_prev) and not a borrowed view: its use here, in
    every step, keeps the record and so the arrays the driver's views borrow alive over the
    whole loop (numba frees a variable after its last use)."""
    e_prev = bw.e_prev
    q, n = ic[IC.Q], y.shape[0]
    if ic[IC.STEPS_AT] > q:  # time to consider a new step and order
        ratio, q_new = _order_change(q, fc[FC.DSM], e, e_prev, z, y, rtol, floor, nd, True, max_order)
        if ratio >= MIN_CHANGE:
            ratio = min(ratio, MAX_GROWTH)
            if q_new > q:  # the new column from this step's correction: z_{q+1} ≈ l_q e/(q + 1)
                lq = EL[q, q] / (q + 1)
                for i in range(n):
                    z[q + 1, i] = lq * e[i]
            ic[IC.Q] = q_new
            _rescale(z, q_new, ratio, n)
            fc[FC.H] *= ratio
        ic[IC.STEPS_AT] = 0
    for i in range(n):
        e_prev[i] = e[i]
    extremes[EXTREME.H_LAST] = fc[FC.H]


#: The problem a template is built for (problem.build sets it in the built copy's globals).
PB = None


def _bdf_loop(y0, settings, problem_args, outputs):
    """As rosenbrock's loop (same records and outputs, no tableau), by BDF: the template of
    :func:`make_integrate_bdf`.

    In ``out.trace`` an error of inf marks a step whose Newton iteration did not converge
    (or left the physical range); the worst-state column is -1 throughout.
    """
    st, out, args = named_settings(settings), named_outputs(outputs), PB.pack_args(problem_args)
    rtol, nd, max_order = st.rtol * RTOL_FACTOR, st.nd, min(st.max_order, MAX_ORDER)
    ws, bw, ic, fc = _start(PB, y0, st, args, out)
    # the records' arrays taken out once a call and handed to the pieces as plain arrays: a
    # record's array field read in the loop is an NRT incref and decref at every step; and
    # borrowed (_jit.borrowed: no reference counting of the views). What holds the arrays
    # meanwhile: the caller (settings, outputs, the problem's arguments), ws (used after the
    # loop, so alive through it) and bw (handed to _order_and_step every step). The records
    # themselves stay as they are: borrowed copies of them (problem.borrowed_workspace, as the
    # Rosenbrock loop has) made a cold compile about 2 s longer for no measurable gain here
    # (docs/numerics.md)
    b = borrowed
    z, z_saved, e, fit = b(bw.z), b(bw.z_saved), b(bw.e), b(bw.fit)
    y, f0, ynew, fnew = b(ws.y), b(ws.f0), b(ws.ynew), b(ws.fnew)
    aux, lock, free, contact = b(ws.aux), b(ws.lock), b(ws.free), b(ws.contact)
    ytmp, f1, aux_tmp, jac, lu, piv = b(ws.ytmp), b(ws.f1), b(ws.aux_tmp), b(ws.jac), b(ws.lu), b(ws.piv)
    a1, a2, a3, a4 = b(ws.rhs_args[0]), b(ws.rhs_args[1]), b(ws.rhs_args[2]), b(ws.rhs_args[3])
    w1, w2 = b(ws.scratch[0]), b(ws.scratch[1])
    floor, breaks, stop = b(st.floor), b(st.breaks), b(st.stop)
    counts, trace, extremes, events = b(out.counts), b(out.trace), b(out.extremes), b(out.events)
    while fc[FC.THETA] < st.theta_end:
        if stop[0] != 0:
            return STATUS.STOPPED
        if not _attempt(PB, z, z_saved, e, fit, y, f0, ynew, ytmp, f1, aux_tmp, lock, jac, lu, piv, a1, a2, a3, a4,
                        w1, w2, floor, breaks, counts, st, ic, fc, rtol):  # fmt: skip
            status = _newton_failed(PB, z, z_saved, ynew, counts, trace, ic, fc)
            if status != STATUS.OK:
                return status
            continue
        if not _error_test(z, z_saved, e, y, ynew, floor, nd, counts, trace, ic, fc, rtol):
            if fc[FC.H] < H_MIN:
                return STATUS.STEP_UNDERFLOW
            continue
        _accept_step(PB, z, e, y, f0, ynew, fnew, aux, lock, free, contact, a1, a2, a3, a4, w1, w2, breaks, counts,
                     extremes, events, args, ws, st, out, ic, fc)  # fmt: skip
        _order_and_step(z, e, bw, y, floor, nd, max_order, extremes, ic, fc, rtol)
    _end_rows(ws, st, out, ic[IC.J_OUT])
    return STATUS.OK


def make_integrate_bdf(problem, qualname: str):
    """The compiled BDF loop for ``problem`` (problem.make_problem), named ``qualname``:
    ``integrate_bdf(y0, settings, args, outputs) -> status`` (see :func:`_bdf_loop`)."""
    return build(_bdf_loop, problem, qualname)


#: The expander's BDF loop (numerics.expander), under the name (and disk-cache file) it had
#: before the loop took a problem: the dashboard's warm-up (app/warmup.py) and the second
#: process of a cold start (rvmodel._aside) follow it by that name. The template above does
#: not name the expander; only this line does.
integrate_bdf = make_integrate_bdf(EXPANDER, "integrate_bdf")
