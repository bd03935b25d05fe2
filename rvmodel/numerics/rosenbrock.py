"""A compiled, adaptive Rosenbrock (linearly implicit) integrator for one revolution.

The chamber equations are stiff where a small volume meets an open port (the newborn
pocket near θ = 0, the discharge chamber near 2π), the motor load couples the speed
stiffly and a vane–slot contact rings at kHz: explicit steps blow up there (docs/model.md
§9). A Rosenbrock method solves one linear system per stage with the matrix
I/(hγ) − J, factorised once per step, and needs no Newton iteration.

Methods (one step loop, the method is a tableau; docs/numerics.md, NR-3, for the comparison):

- **Rodas4** (Hairer & Wanner, Solving ODEs II, §VI.4): order 4, 6 stages, L-stable and
  stiffly accurate, embedded order-3 solution, a stiff-aware order-3 dense output. On this
  model the fastest of the three at rtol 1e-5 (docs/numerics.md, NR-3), ``method="rodas4"``
  (the default before the BDF).
- **Rodas5P** (Steinebach 2023, BIT 63, 27): order 5, 8 stages, the same properties one
  order higher; more accurate per step, but slower here.
- **ROS2** (Verwer, Spee, Blom, Hundsdorfer 1999, SIAM J. Sci. Comput. 20, 1456): order 2,
  2 stages, a W-method (its order holds for any matrix in place of J, so the Jacobian is
  reused for a few steps); cubic Hermite dense output. The integrator before Rodas4, and
  the loose warm-up's (solver.WARMUP_METHOD).

(``rvmodel.numerics.bdf``, the variable-order BDF built from this module's pieces, is the default
integrator: docs/numerics.md, NR-2.)

All are written in the transformed form of Hairer & Wanner (§IV.7, Eq. 7.25):

    (I/(hγ) − J) U_i = f(θ + c_i h, y + Σ_j a_ij U_j) + Σ_j (c_ij/h) U_j + h d_i ∂f/∂θ,
    y₁ = y + Σ b_i U_i,   error estimate Σ ê_i U_i.

The Jacobian is taken by forward differences over the ``nd`` leading states the
right-hand side depends on and over θ (∂f/∂θ: the ports and volumes depend on the angle).
The trailing states (time and the books) are pure integrals: their rows of J are kept,
so that linear invariants (the mass books) hold to round-off, but they take no part in
the linear solve or the error norm. The steps are not tied to the 1° output grid: the
output rows come from the method's dense output; the steps are clipped only at the
angles where a port schedule has a corner (``breaks``), where the right-hand side is not
smooth.

**Flow reversals.** Where a port flow or the leakage changes sign, the enthalpy it carries
switches to the other side's (kernel.rhs): a kink, continuous but with a slope jump of
dṁ/dp · Δh, which is large at an open port (the discharge chamber sits within about 1 Pa
of p_out, the suction chamber within a few Pa of p_in while the inlet is open). The stages
of a stiff step overshoot such a reversal even where the solution never reaches it, and
the step control, which assumes a smooth function, then rejects step after step.
Each step therefore holds every flow in the direction its pressure difference has at the
step's start (``hold``; kernel.rhs ``lock``); outputs and step ends are evaluated free.
A reversal on the solution itself falls inside one step, which integrates its remainder
with the held enthalpy: since the flow is zero at the reversal, that costs an error of
second order in the step (tests/test_reference.py; the measurements: docs/numerics.md, NR-5).

scipy's LSODA on the same right-hand side is the slow reference (tests/test_reference.py,
``python -m rvmodel.bench``).
"""

from __future__ import annotations

import numpy as np

from .._jit import borrowed, inline_jit, jit
from .expander import EXPANDER
from .layout import COUNT, EXTREME, STATUS
from .problem import (
    borrowed_outputs,
    borrowed_settings,
    borrowed_workspace,
    build,
    make_workspace,
    named_outputs,
    named_settings,
)

# --- step-size control (Hairer & Wanner II, §IV.8) ----------------------------------------
#: Safety factor on the optimal step from the error estimate.
SAFETY = 0.9
#: Smallest and largest ratio of the next step to this one.
MIN_FACTOR = 0.2
MAX_FACTOR = 6.0
#: Step ratio after a step that failed because a stage left the physical range (m, T, ω ≤ 0).
RANGE_FACTOR = 0.25
#: Smallest step (rad) before the integration gives up (status STEP_UNDERFLOW).
H_MIN = 1e-12
#: Relative step of the forward-difference Jacobian.
JAC_EPS = 1e-7

# --- method tableaus ----------------------------------------------------------------------
METHOD_ROS2, METHOD_RODAS4, METHOD_RODAS5P = 0, 1, 2
METHOD_NAMES = {"ros2": METHOD_ROS2, "rodas4": METHOD_RODAS4, "rodas5p": METHOD_RODAS5P}


class Tableau:
    """Coefficients of one Rosenbrock method in the transformed form (see the module docstring).

    ``a``, ``c_mat`` (s, s) strictly lower triangular; ``c``, ``d``, ``b``, ``e`` (s,);
    ``dense`` (n_dense, s) rows of the stiff-aware interpolant (empty: cubic Hermite);
    ``order`` of the embedded estimate + 1 sets the step-size exponent; ``jac_reuse``
    accepted steps a Jacobian is kept for (1 = fresh every step: Rodas needs the exact J).
    """

    def __init__(self, name, gamma, a, c_mat, c, d, b, e, dense, err_order, jac_reuse):
        self.name = name
        self.gamma = float(gamma)
        s = len(c)
        self.a = np.zeros((s, s))
        self.c_mat = np.zeros((s, s))
        for i, row in enumerate(a):
            self.a[i, : len(row)] = row
        for i, row in enumerate(c_mat):
            self.c_mat[i, : len(row)] = row
        self.c = np.array(c, dtype=float)
        self.d = np.array(d, dtype=float)
        self.b = np.array(b, dtype=float)
        self.e = np.array(e, dtype=float)
        self.dense = np.array(dense, dtype=float).reshape(len(dense), s) if len(dense) else np.zeros((0, s))
        self.err_order = int(err_order)
        self.jac_reuse = int(jac_reuse)


def _ros2():
    g = 1.0 + 1.0 / np.sqrt(2.0)
    # ROS2 with U_i = hγ k_i: a21 = 1/γ, c21 = −2/γ, y₁ = y + (3U₁ + U₂)/(2γ), error (U₁ + U₂)/(2γ)
    return Tableau(
        "ros2", g, [[], [1.0 / g]], [[], [-2.0 / g]], [0.0, 1.0], [g, -g],
        [1.5 / g, 0.5 / g], [0.5 / g, 0.5 / g], [], err_order=1, jac_reuse=3,
    )  # fmt: skip


def _rodas4():
    # Hairer & Wanner II, Table 7.2 ("RODAS"); dense output coefficients of their RODAS code
    a = [[], [1.544], [0.9466785280815826, 0.2557011698983284],
         [3.314825187068521, 2.896124015972201, 0.9986419139977817],
         [1.221224509226641, 6.019134481288629, 12.53708332932087, -0.687886036105895],
         [1.221224509226641, 6.019134481288629, 12.53708332932087, -0.687886036105895, 1.0]]  # fmt: skip
    cm = [[], [-5.6688], [-2.430093356833875, -0.2063599157091915],
          [-0.1073529058151375, -9.594562251023355, -20.47028614809616],
          [7.496443313967647, -10.24680431464352, -33.99990352819905, 11.7089089320616],
          [8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136,
           -6.058818238834054]]  # fmt: skip
    b = a[5][:5] + [1.0]  # stiffly accurate: y₁ is the last stage's argument plus U₆
    dense = [[10.12623508344586, -7.487995877610167, -34.80091861555747, -7.992771707568823, 1.025137723295662, 0.0],
             [-0.6762803392801253, 6.087714651680015, 16.43084320892478, 24.76722511418386, -6.594389125716872,
              0.0]]  # fmt: skip
    return Tableau("rodas4", 0.25, a, cm, [0.0, 0.386, 0.21, 0.63, 1.0, 1.0],
                   [0.25, -0.1043, 0.1035, -0.0362, 0.0, 0.0], b, [0, 0, 0, 0, 0, 1.0], dense,
                   err_order=3, jac_reuse=1)  # fmt: skip


def _rodas5p():
    # Steinebach (2023), BIT Numer. Math. 63, 27 (coefficients as published with OrdinaryDiffEq.jl)
    row6 = [-7.502846399306121, 2.561846144803919, -11.627539656261098, -0.18268767659942256, 0.030198172008377946]
    a = [[], [3.0], [2.849394379747939, 0.45842242204463923],
         [-6.954028509809101, 2.489845061869568, -10.358996098473584],
         [2.8029986275628964, 0.5072464736228206, -0.3988312541770524, -0.04721187230404641],
         row6, row6 + [1.0], row6 + [1.0, 1.0]]  # fmt: skip
    cm = [[], [-14.155112264123755], [-17.97296035885952, -2.859693295451294],
          [147.12150275711716, -1.41221402718213, 71.68940251302358],
          [165.43517024871676, -0.4592823456491126, 42.90938336958603, -5.961986721573306],
          [24.854864614690072, -3.0009227002832186, 47.4931110020768, 5.5814197821558125, -0.6610691825249471],
          [30.91273214028599, -3.1208243349937974, 77.79954646070892, 34.28646028294783, -19.097331116725623,
           -28.087943162872662],
          [37.80277123390563, -3.2571969029072276, 112.26918849496327, 66.9347231244047, -40.06618937091002,
           -54.66780262877968, -9.48861652309627]]  # fmt: skip
    dense = [[25.948786856663858, -2.5579724845846235, 10.433815404888879, -2.3679251022685204, 0.524948541321073,
              1.1241088310450404, 0.4272876194431874, -0.17202221070155493],
             [-9.91568850695171, -0.9689944594115154, 3.0438037242978453, -24.495224566215796, 20.176138334709044,
              15.98066361424651, -6.789040303419874, -6.710236069923372],
             [11.419903575922262, 2.8879645146136994, 72.92137995996029, 80.12511834622643, -52.072871366152654,
              -59.78993625266729, -0.15582684282751913, 4.883087185713722]]  # fmt: skip
    return Tableau("rodas5p", 0.21193756319429014, a, cm,
                   [0.0, 0.6358126895828704, 0.4095798393397535, 0.9769306725060716, 0.4288403609558664, 1.0, 1.0, 1.0],
                   [0.21193756319429014, -0.42387512638858027, -0.3384627126235924, 1.8046452872882734,
                    2.325825639765069, 0.0, 0.0, 0.0],
                   row6 + [1.0, 1.0, 1.0], [0, 0, 0, 0, 0, 0, 0, 1.0], dense, err_order=4, jac_reuse=1)  # fmt: skip


TABLEAUS = {METHOD_ROS2: _ros2(), METHOD_RODAS4: _rodas4(), METHOD_RODAS5P: _rodas5p()}


# --- linear algebra -----------------------------------------------------------------------
@inline_jit
def _lu_factor(a, piv, n):
    """LU factorisation of a[:n, :n] in place with partial pivoting (row swaps in ``piv``)."""
    for c in range(n):
        p = c
        big = abs(a[c, c])
        for r in range(c + 1, n):
            if abs(a[r, c]) > big:
                big = abs(a[r, c])
                p = r
        piv[c] = p
        if p != c:
            for j in range(n):
                tmp = a[c, j]
                a[c, j] = a[p, j]
                a[p, j] = tmp
        inv = 1.0 / a[c, c]
        for r in range(c + 1, n):
            f = a[r, c] * inv
            a[r, c] = f
            if f != 0.0:
                for j in range(c + 1, n):
                    a[r, j] -= f * a[c, j]


@inline_jit
def _lu_solve(lu, piv, b, n):
    """Solve (LU) x = b in place for the factorisation of :func:`_lu_factor`."""
    for c in range(n):  # the row swaps first (the factors were swapped with their rows)
        p = piv[c]
        if p != c:
            tmp = b[c]
            b[c] = b[p]
            b[p] = tmp
    for c in range(n):
        for r in range(c + 1, n):
            b[r] -= lu[r, c] * b[c]
    for r in range(n - 1, -1, -1):
        s = b[r]
        for j in range(r + 1, n):
            s -= lu[r, j] * b[j]
        b[r] = s / lu[r, r]


# --- pieces of a step ---------------------------------------------------------------------
# The functions below take the problem's hooks (``pb``, problem.make_problem) and the loop's
# records (``ws`` problem.Workspace, ``st`` problem.Settings, ``out`` problem.Outputs,
# ``args`` the problem's own arguments); the loop itself is a template built per problem
# (problem.build), so none of them names the expander.
@inline_jit
def _jacobian(pb, theta, y, f0, ytmp, f1, jac, aux, lock, a1, a2, a3, a4, w1, w2, floor, nd, d_out, with_theta):
    """Forward differences at (θ, y) (f0 = f(θ, y)): jac[:, :nd] = ∂f/∂y over the nd dynamic
    states, jac[:, nd] = ∂f/∂θ (only ``with_theta``: a Rosenbrock method needs it, a BDF's
    Newton iteration does not), with the held directions ``lock``; ``ytmp``, ``f1``, ``aux`` are
    work arrays, a1..a4 and w1, w2 the right-hand side's slots and work arrays (problem.py).
    Returns the number of right-hand sides it took.

    Plain arrays, not the records: the loops unpack their records once a call and hand the
    arrays on (a record's array field read is an NRT incref and decref, here at each Jacobian)."""
    n = y.shape[0]
    n_col = nd + 1 if with_theta else nd
    for c in range(n_col):
        for i in range(n):
            ytmp[i] = y[i]
        if c < nd:
            dlt = JAC_EPS * max(abs(y[c]), floor[c])
            ytmp[c] += dlt
            pb.rhs(theta, ytmp, a1, a2, a3, a4, f1, aux, w1, w2, lock)
        else:
            dlt = JAC_EPS * max(d_out, 1e-3)
            pb.rhs(theta + dlt, ytmp, a1, a2, a3, a4, f1, aux, w1, w2, lock)
        for i in range(n):
            jac[i, c] = (f1[i] - f0[i]) / dlt
    return n_col


@inline_jit
def _free_rhs(pb, theta, y, ws, dy, aux):
    """The right-hand side at (θ, y) into dy and aux with every flow free (ws.free)."""
    a, w = ws.rhs_args, ws.scratch
    pb.rhs(theta, y, a[0], a[1], a[2], a[3], dy, aux, w[0], w[1], ws.free)


@inline_jit
def _iteration_matrix(jac, h, gamma, nd, lu, piv):
    """Factorise I/(hγ) − J over the dynamic block."""
    inv = 1.0 / (h * gamma)
    for i in range(nd):
        for c in range(nd):
            lu[i, c] = -jac[i, c]
        lu[i, i] += inv
    _lu_factor(lu, piv, nd)


@inline_jit
def _rosenbrock_step(pb, theta, h, ws, args, nd, m, U, err_vec):
    """One step from (θ, ws.y) into ws.ynew with coefficients ``m``; U[i] the stage increments.

    Returns False if a stage left the physical range (the step is then rejected).
    """
    ytmp, f1, y, f0, jac, ynew = ws.ytmp, ws.f1, ws.y, ws.f0, ws.jac, ws.ynew
    aux, lock, lu, piv = ws.aux_tmp, ws.lock, ws.lu, ws.piv  # out of the records once
    a1, a2, a3, a4 = ws.rhs_args  # the right-hand side's slots (problem.py)
    w1, w2 = ws.scratch
    a, cm, c, d, b, e, gamma = m
    n = y.shape[0]
    s = c.shape[0]
    hg = h * gamma
    inv_h = 1.0 / h
    for i in range(s):
        if i == 0:
            fi = f0
        else:
            for k in range(n):
                acc = y[k]
                for j in range(i):
                    acc += a[i, j] * U[j, k]
                ytmp[k] = acc
            if not pb.physical(ytmp):
                return False
            pb.rhs(theta + c[i] * h, ytmp, a1, a2, a3, a4, f1, aux, w1, w2, lock)
            fi = f1
        ui = U[i]
        for k in range(n):
            acc = fi[k] + h * d[i] * jac[k, nd]
            for j in range(i):
                acc += cm[i, j] * inv_h * U[j, k]
            ui[k] = acc
        _lu_solve(lu, piv, ui, nd)
        for k in range(nd, n):  # integrals: no coupling back, U = hγ (r + J U_dyn)
            acc = ui[k]
            for j in range(nd):
                acc += jac[k, j] * ui[j]
            ui[k] = hg * acc
    for k in range(n):
        acc = y[k]
        err = 0.0
        for i in range(s):
            acc += b[i] * U[i, k]
            err += e[i] * U[i, k]
        ynew[k] = acc
        err_vec[k] = err
    return pb.physical(ynew)


@jit
def _error_norm(err_vec, y, ynew, rtol, floor, nd):
    """RMS of the error estimate over the dynamic states, each on rtol·(|y| + floor)."""
    acc = 0.0
    for i in range(nd):
        sc = rtol * (max(abs(y[i]), abs(ynew[i])) + floor[i])
        r = err_vec[i] / sc
        acc += r * r
    return np.sqrt(acc / nd)


@jit
def _worst_component(err_vec, y, ynew, rtol, floor, nd):
    """Index of the state with the largest scaled error (for the trace)."""
    worst = 0
    big = -1.0
    for i in range(nd):
        r = abs(err_vec[i]) / (rtol * (max(abs(y[i]), abs(ynew[i])) + floor[i]))
        if r > big:
            big = r
            worst = i
    return worst


@jit
def _step_factor(err, err_order, rejected):
    """Ratio of the next step to this one: SAFETY·err^(−1/(q+1)), clipped; no growth after a rejection."""
    if not np.isfinite(err):
        return MIN_FACTOR
    fac = SAFETY * max(err, 1e-10) ** (-1.0 / (err_order + 1.0))
    hi = 1.0 if rejected else MAX_FACTOR
    return min(hi, max(MIN_FACTOR, fac))


@inline_jit
def _trace_row(counts, trace, theta, h, err, worst):
    """Record an attempted step (before its counts change) in the trace (out.trace), as far as
    it has rows (plain arrays: see _jacobian)."""
    n_try = counts[COUNT.STEPS] + counts[COUNT.REJECTED]
    if n_try < trace.shape[0]:
        trace[n_try, 0] = theta
        trace[n_try, 1] = h
        trace[n_try, 2] = err
        trace[n_try, 3] = worst


@inline_jit
def _dense_state(t, y0, y1, f0, f1, h, U, dense, out):
    """State at the fraction t ∈ [0, 1] of the step: the method's interpolant, or cubic Hermite."""
    n = y0.shape[0]
    nh = dense.shape[0]
    t1 = 1.0 - t
    for k in range(n):
        if nh == 0:
            out[k] = t1 * y0[k] + t * y1[k] + t * (t - 1.0) * (
                (1.0 - 2.0 * t) * (y1[k] - y0[k]) + (t - 1.0) * h * f0[k] + t * h * f1[k])  # fmt: skip
        else:
            poly = 0.0
            for r in range(nh - 1, -1, -1):
                kr = 0.0
                for i in range(U.shape[0]):
                    kr += dense[r, i] * U[i, k]
                poly = kr + t * poly
            out[k] = t1 * y0[k] + t * (y1[k] + t1 * poly)


@inline_jit
def _write_output(j, ystate, aux, out):
    out_y, out_aux = out.y, out.aux
    for i in range(ystate.shape[0]):  # loops, not slices: see problem.make_workspace
        out_y[j, i] = ystate[i]
    for i in range(aux.shape[0]):
        out_aux[j, i] = aux[i]


@inline_jit
def _end_rows(ws, st, out, j_out):
    """Rows left after the last step (round-off at the end): the end state."""
    while j_out <= st.n_out:
        _write_output(j_out, ws.y, ws.aux, out)
        j_out += 1


@inline_jit
def _rows_in_step(pb, j_out, theta, h, theta_new, U, dense, ws, st, args, out):
    """Write the output rows j_out, … that fall in the step (θ, θ_new]; returns the next row.

    A row at the step end takes the end state ws.ynew and its outputs ws.aux; a row inside
    the step the method's dense output, with its outputs from one right-hand side there.
    """
    d_out = st.d_out
    while j_out <= st.n_out and j_out * d_out <= theta_new + 1e-12 * d_out:
        t_out = j_out * d_out
        if abs(t_out - theta_new) <= 1e-12 * d_out:
            _write_output(j_out, ws.ynew, ws.aux, out)
        else:
            _dense_state((t_out - theta) / h, ws.y, ws.ynew, ws.f0, ws.fnew, h, U, dense, ws.ydense)
            _dense_row(pb, j_out, t_out, ws, args, out)
        j_out += 1
    return j_out


@inline_jit
def _dense_row(pb, j_out, t_out, ws, args, out):
    """Output row j_out at t_out (rad) from the interpolated state ws.ydense: its outputs from
    one free right-hand side there, and what the problem observes at a row."""
    _free_rhs(pb, t_out, ws.ydense, ws, ws.dy, out.aux[j_out])
    out.counts[COUNT.RHS] += 1
    ydense, out_y = ws.ydense, out.y
    for i in range(ydense.shape[0]):
        out_y[j_out, i] = ydense[i]
    pb.observe_row(out.aux[j_out], out.extremes)


#: Points inside a step in contact where the force and torque are sampled (dense output).
N_INSIDE = 3


@inline_jit
def _sample_inside(pb, theta, h, U, dense, ws, args, out):
    """What the problem observes inside a step (the expander: the largest |contact force|
    and the torque extremes) at N_INSIDE points of the dense output."""
    for q in range(1, N_INSIDE + 1):
        t = q / (N_INSIDE + 1.0)
        _dense_state(t, ws.y, ws.ynew, ws.f0, ws.fnew, h, U, dense, ws.ydense)
        _sample_point(pb, theta + t * h, ws, args, out)


@inline_jit
def _sample_point(pb, theta, ws, args, out):
    """One free right-hand side at the interpolated state ws.ydense at θ, and what the
    problem observes there."""
    _free_rhs(pb, theta, ws.ydense, ws, ws.dy, ws.aux_tmp)
    pb.observe_inside(ws.aux_tmp, out.extremes)


@inline_jit
def _clip_step(theta, h, breaks, theta_end, d_out, i_break):
    """The step ends at the next corner of the right-hand side (``breaks``, rad), or at the end.

    Returns (h, t_next, hit): the step, the next corner and whether the step reaches it;
    a step that would leave a sliver before the corner becomes the first of two even ones.
    """
    t_next = breaks[i_break] if i_break < breaks.shape[0] else theta_end
    hit = theta + h >= t_next - 1e-9 * d_out
    if hit:
        h = t_next - theta
    elif theta + 1.5 * h > t_next:
        h = 0.5 * (t_next - theta)
    return h, t_next, hit


@inline_jit
def _begin(pb, ws, st, args, out):
    """The first row at θ = 0: the counts from zero, f₀ and the outputs at ws.y, what the
    problem observes at the start and (if ``st.hold``) the first step's held directions;
    returns the index of the first corner after θ = 0."""
    out.counts[:] = 0
    _free_rhs(pb, 0.0, ws.y, ws, ws.f0, ws.aux)
    out.counts[COUNT.RHS] += 1
    if st.hold:
        pb.hold(ws.aux, args, ws.lock)
    pb.observe_start(0.0, ws.y, ws.aux, args, out.extremes, ws.contact)
    _write_output(0, ws.y, ws.aux, out)
    i_break = 0
    while i_break < st.breaks.shape[0] and st.breaks[i_break] <= 1e-9 * st.d_out:
        i_break += 1
    return i_break


@inline_jit
def _end_rhs(pb, theta_new, ws, out):
    """The free right-hand side at an accepted step's end (ws.ynew): ws.fnew and ws.aux."""
    _free_rhs(pb, theta_new, ws.ynew, ws, ws.fnew, ws.aux)
    out.counts[COUNT.RHS] += 1


@inline_jit
def _accept(pb, theta, h, theta_new, U, dense, ws, st, args, out, j_out, i_break):
    """Take an accepted step (θ, θ_new]: its outputs and what the problem observes; ws.y and
    ws.f0 become the end's. Returns (θ_new, the next output row, the index of the next corner).
    """
    _end_rhs(pb, theta_new, ws, out)
    j_out = _rows_in_step(pb, j_out, theta, h, theta_new, U, dense, ws, st, args, out)
    if pb.in_contact(ws.aux, args, ws.contact):
        # in contact at either end: the force peaks inside the step; sample the dense output
        _sample_inside(pb, theta, h, U, dense, ws, args, out)
        out.counts[COUNT.RHS] += N_INSIDE
    i_break = _finish_step(pb, theta_new, ws.y, ws.f0, ws.ynew, ws.fnew, ws.aux, ws.contact, st.breaks, st.d_out, args,
                           out.counts, out.extremes, out.events, i_break)  # fmt: skip
    return theta_new, j_out, i_break


@inline_jit
def _finish_step(pb, theta_new, y, f0, ynew, fnew, aux, contact, breaks, d_out, args, counts, extremes, events,
                 i_break):  # fmt: skip
    """After an accepted step's outputs: y and f0 (ws) become the end's (ynew, fnew), the
    corners passed are counted off (returns the next one's index), and what the problem
    observes at the end (plain arrays: see _jacobian)."""
    for i in range(y.shape[0]):
        y[i] = ynew[i]
        f0[i] = fnew[i]
    while i_break < breaks.shape[0] and breaks[i_break] <= theta_new + 1e-9 * d_out:
        i_break += 1
    counts[COUNT.STEPS] += 1
    pb.observe_end(theta_new, y, aux, args, extremes, counts, events, contact)
    return i_break


#: The problem a template is built for (problem.build sets it in the built copy's globals).
PB = None


def _rosenbrock_loop(y0, settings, problem_args, method, outputs):
    """Integrate dy/dθ from θ = 0 to the settings' end (rad), writing n_out + 1 equally spaced
    rows: the template of :func:`make_integrate` (its arguments and status there)."""
    st, out, args = named_settings(settings), named_outputs(outputs), PB.pack_args(problem_args)
    a, cm, c, d, b, e, gamma, dense, err_order, jac_reuse = method
    coeffs = (borrowed(a), borrowed(cm), borrowed(c), borrowed(d), borrowed(b), borrowed(e), gamma)  # copied a step
    dense = borrowed(dense)
    s = c.shape[0]
    owner = make_workspace(PB, y0, st.nd, args)  # alive over the loop: _end_rows uses it after
    ws, st, out = borrowed_workspace(owner), borrowed_settings(st), borrowed_outputs(out)  # (bdf._bdf_loop)
    a1, a2, a3, a4 = ws.rhs_args  # the right-hand side's slots (problem.py), once a call
    w1, w2 = ws.scratch
    U = np.empty((s, y0.shape[0]))
    err_vec = np.empty(y0.shape[0])
    theta = 0.0
    i_break = _begin(PB, ws, st, args, out)
    j_out = 1
    h = min(st.h_init, st.d_out)
    jac_age = jac_reuse
    h_lu = -1.0
    rejected = False
    while theta < st.theta_end:
        if st.stop[0] != 0:
            return STATUS.STOPPED
        h, t_next, hit = _clip_step(theta, h, st.breaks, st.theta_end, st.d_out, i_break)
        if jac_age >= jac_reuse:
            out.counts[COUNT.RHS] += _jacobian(PB, theta, ws.y, ws.f0, ws.ytmp, ws.f1, ws.jac, ws.aux_tmp, ws.lock,
                                               a1, a2, a3, a4, w1, w2, st.floor, st.nd, st.d_out, True)  # fmt: skip
            out.counts[COUNT.JACOBIANS] += 1
            jac_age = 0
            h_lu = -1.0
        if h != h_lu:
            _iteration_matrix(ws.jac, h, gamma, st.nd, ws.lu, ws.piv)
            h_lu = h
        ok = _rosenbrock_step(PB, theta, h, ws, args, st.nd, coeffs, U, err_vec)
        out.counts[COUNT.RHS] += s - 1
        err = _error_norm(err_vec, ws.y, ws.ynew, st.rtol, st.floor, st.nd) if ok else np.inf
        worst = _worst_component(err_vec, ws.y, ws.ynew, st.rtol, st.floor, st.nd) if ok else -1.0
        _trace_row(out.counts, out.trace, theta, h, err, worst)
        if not (ok and err <= 1.0):
            out.counts[COUNT.REJECTED] += 1
            h *= _step_factor(err, err_order, True) if ok else RANGE_FACTOR
            if jac_age > 0:  # a stale Jacobian may be the cause
                jac_age = jac_reuse
            rejected = True
            if h < H_MIN:
                return STATUS.RANGE if not ok else STATUS.STEP_UNDERFLOW
            continue
        theta, j_out, i_break = _accept(PB, theta, h, t_next if hit else theta + h, U, dense, ws, st, args, out,
                                        j_out, i_break)  # fmt: skip
        if st.hold:
            PB.hold(ws.aux, args, ws.lock)
        jac_age += 1
        h = h * _step_factor(err, err_order, rejected)
        rejected = False
        out.extremes[EXTREME.H_LAST] = h
    _end_rows(owner, st, out, j_out)
    return STATUS.OK


def make_integrate(problem, qualname: str):
    """The compiled Rosenbrock loop for ``problem`` (problem.make_problem), named ``qualname``:
    ``integrate(y0, settings, args, method, outputs) -> status``.

    Parameters
    ----------
    y0 : (n,) initial state
    settings : the fields of problem.Settings (tolerances, output grid, corners ``breaks``,
        ``hold``, ``stop``), a plain tuple (problem.settings)
    args : the problem's own arguments, handed to its hooks (expander.args)
    method : tuple (a, c_mat, c, d, b, e, γ, dense, q, reuse) (:func:`method_args`)
    outputs : the fields of problem.Outputs (problem.outputs): rows ``y``, ``aux``; ``events``
        (the expander: angle, rad, and approach speed, m/s, of each vane knock); ``counts``
        int64 (layout.COUNT): steps, rejected, Jacobians, right-hand sides, events; ``extremes`` (layout.EXTREME): last
        step (rad) and what the problem records (the expander: largest |contact force|, N,
        largest and smallest load torque, N·m); ``trace`` (max_tries, 4): start (rad), step
        (rad), error norm (inf: a stage left the physical range) and the state with the
        largest scaled error (-1: none) of every attempted step, as far as it has rows

    Returns the status (layout.STATUS): OK, RANGE (a state left its physical range),
    STEP_UNDERFLOW, STOPPED.
    """
    return build(_rosenbrock_loop, problem, qualname)


#: The expander's Rosenbrock loop (numerics.expander), under the name (and disk-cache file)
#: it had before the loop took a problem (the dashboard's warm-up follows it by that name).
#: The template above does not name the expander; only this line does.
integrate = make_integrate(EXPANDER, "integrate")


def method_args(method: int):
    """The tuple the loop takes as ``method`` for ``method`` (METHOD_*)."""
    t = TABLEAUS[method]
    return (t.a, t.c_mat, t.c, t.d, t.b, t.e, t.gamma, t.dense, t.err_order, t.jac_reuse)
